#!/usr/bin/env bash
# install-deps.sh PKG... - install the Debian packages that are missing.
# As root it runs apt-get (one 'apt-get update' first); otherwise it names
# what is missing and fails, so that nothing half-builds.
# One install at a time: `make` runs its jobs in parallel, and several of
# them may call this script at once (apt-get and dpkg refuse a second
# run), so the install holds a lock and looks again once it has it.
set -euo pipefail
missing_of() {
    missing=()
    for pkg in "$@"; do
        status=$(dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null || true)
        [ "$status" = "install ok installed" ] || missing+=("$pkg")
    done
}
missing_of "$@"
[ ${#missing[@]} -eq 0 ] && exit 0
if [ "$(id -u)" -ne 0 ]; then
    echo "install-deps: missing Debian packages: ${missing[*]}" >&2
    echo "install-deps: run as root, or: sudo apt-get install ${missing[*]}" >&2
    exit 1
fi
lock=/var/lock/plim-install-deps.lock
[ -d /var/lock ] || lock=/tmp/plim-install-deps.lock
exec 9>"$lock"
flock 9
missing_of "$@"   # what another run installed meanwhile
[ ${#missing[@]} -eq 0 ] && exit 0
echo "install-deps: installing ${missing[*]}"
export DEBIAN_FRONTEND=noninteractive
apt-get update -qq
apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
