"""Check the PLIM report's polynomial/sequence tables against plim.sequence.

Run: .venv/bin/python tools/check_report_tables.py REPORT.txt

REPORT.txt is the plain text of the report (M. Fiala, "Pseudo-Random Linear
Image Marker (PLIM) Self-Identifying Marker System", NRC 2004), its table rows
tab-separated. Prints every row that disagrees and a summary;
docs/sequences.md lists them. Exit status 1 when the file cannot be read or
holds no table, 2 for bad arguments.
"""
import argparse, os, re, sys, collections
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, 'host'))
from plim import sequence as sq

PROG = 'check_report_tables'
ORD = {'7th': 7, '8th': 8, '9th': 9, '10th': 10}

# ---- independent reference (does not use plim) to cross-check the implementation
def lfsr(word_bits, n):
    M = len(word_bits) - 1
    a = [int(c) for c in word_bits]
    s = [1] + [0] * (M - 1)
    while len(s) < n:
        t = len(s) - M
        s.append(sum(a[j] & s[t + j] for j in range(M)) & 1)
    return ''.join(map(str, s[:n]))

def period(word_bits):
    M = len(word_bits) - 1
    a = [int(c) for c in word_bits]
    st = [1] + [0] * (M - 1); start = tuple(st); k = 0
    while True:
        st = st[1:] + [sum(a[j] & st[j] for j in range(M)) & 1]; k += 1
        if tuple(st) == start or k > 2 ** M:
            return k

def prim_list(M):
    return [w for w in range(2 ** M + 1, 2 ** (M + 1), 2)
            if period(format(w, f'0{M+1}b')) == 2 ** M - 1]

def one_edit(printed, correct):
    """positions (0-based in the longer string) where deleting one char of the
    longer string gives the shorter; returns (kind, positions, char)"""
    if len(printed) == len(correct) + 1:
        pos = [i for i in range(len(printed)) if printed[:i] + printed[i+1:] == correct]
        return ('extra', pos, printed[pos[0]] if pos else None)
    if len(printed) + 1 == len(correct):
        pos = [i for i in range(len(correct)) if correct[:i] + correct[i+1:] == printed]
        return ('missing', pos, correct[pos[0]] if pos else None)
    return (None, [], None)

def span(pos):
    return f'{pos[0]}' if len(pos) == 1 else f'{pos[0]}-{pos[-1]}'

def seq_explain(ps, full):
    """smallest insertion/deletion (1 or 2 digits) that turns the printed
    sequence into a correct prefix"""
    for k in (1, 2):
        pos = [i for i in range(len(ps) - k + 1) if full.startswith(ps[:i] + ps[i+k:])]
        if pos:
            n_ok = len(ps) - k
            return (f'has {k} extra digit(s) "{ps[pos[0]:pos[0]+k]}" inserted at position {span(pos)} '
                    f'(0-based; remaining {n_ok} bits correct, tail shifted)')
        pos = [i for i in range(len(ps) + 1) if full.startswith(ps[:i] + full[i:i+k] + ps[i:])
               and (ps[:i] + full[i:i+k] + ps[i:]) != ps]
        if pos:
            return (f'is missing {k} digit(s) "{full[pos[0]:pos[0]+k]}" at position {span(pos)} '
                    f'(0-based; the {len(ps)} printed bits are otherwise correct)')
    return None

def consistent(poly_bits, seq):
    """does the printed sequence obey the recurrence (docs/conventions.md section 1) with the printed polynomial?"""
    M = len(poly_bits) - 1
    a = [int(c) for c in poly_bits]; s = [int(c) for c in seq]
    bad = [t for t in range(len(s) - M) if sum(a[j] & s[t + j] for j in range(M + 1)) & 1]
    return bad

def parse_tables(lines):
    """The tables of the report: (number, caption, caption line, rows)."""
    # ---- parse: blocks of rows after a "Marker ID" header, closed by a "Table N:" caption
    tables, cur = [], None
    for ln, line in enumerate(lines, 1):
        if line.startswith('Marker ID\tGenerating Polynomial'):
            cur = []
            continue
        m = re.match(r'^(\d+)\t([01]+)\t([01]+)\.\.\.\s*$', line)
        if cur is not None and m:
            cur.append((ln, int(m[1]), m[2], m[3]))
            continue
        m = re.match(r'^Table (\d+):(.*)$', line)
        if m and cur is not None:
            tables.append((int(m[1]), m[2].strip(), ln, cur))
            cur = None
        elif cur is not None and line.strip():
            print(f'UNPARSED line {ln}: {line!r}')
    return tables


def check(lines, tables):
    findings, exact, total = [], 0, 0
    impl_ok = True
    seen_ids, obey_count = {}, 0
    for tno, caption, cap_ln, rows in tables:
        # degree of the table: most common printed polynomial length - 1
        M = collections.Counter(len(p) for _, _, p, _ in rows).most_common(1)[0][0] - 1
        P = [int(x) for x in sq.primitive_polys(M)]
        ref = prim_list(M)
        if ref != P:
            impl_ok = False; print(f'IMPLEMENTATION MISMATCH degree {M}')
        print(f'\n== Table {tno} (line {cap_ln}): degree {M}, {len(rows)} rows; '
              f'{len(P)} primitive polys of degree {M}')
        # caption checks
        cd = re.search(r'(\d+)(?:th|st|nd|rd) degree', caption)
        cr = re.search(r'repeats after (\d+) bits', caption)
        cn = re.search(r'The (\d+) orthogonal', caption)
        cb = re.search(r'first (\d+) bits', caption)
        cref = re.search(r'from Table (\d+)', caption)
        if cd and int(cd[1]) != M:
            findings.append((tno, '-', f'caption "{cd[1]}th degree"', f'{M}th degree', 'caption degree wrong'))
        if cr and int(cr[1]) != 2 ** M - 1:
            findings.append((tno, '-', f'caption "repeats after {cr[1]} bits"', f'{2**M-1} bits', 'caption period wrong'))
        if cn and int(cn[1]) != len(P):
            findings.append((tno, '-', f'caption "{cn[1]} sequences"', f'{len(P)}', 'caption count wrong'))
        if cref and int(cref[1]) == tno:
            findings.append((tno, '-', f'caption "from Table {cref[1]}"', f'from Table {tno-1}', 'caption self-reference'))
        if '³²' in caption:
            findings.append((tno, '-', 'caption "28 bits only³²"', '"28 bits only"', 'stray superscript "32" (footnote/OCR artefact)'))
        lens = collections.Counter(len(s) for *_, s in rows)
        if cb and lens.most_common(1)[0][0] != int(cb[1]):
            findings.append((tno, '-', f'caption "first {cb[1]} bits"', f'rows print {lens.most_common(1)[0][0]}',
                             'caption/row bit count disagree'))
        print('   printed sequence lengths:', dict(lens), '| caption says', cb[1] if cb else '?')
        # ordering of printed polynomials (as integers)
        vals = [int(p, 2) for _, _, p, _ in rows]
        nonasc = [rows[i][1] for i in range(1, len(vals)) if vals[i] <= vals[i - 1]]
        print('   printed polynomials ascending:', 'yes' if not nonasc else f'NO, breaks at IDs {nonasc}')
        ids = [r[1] for r in rows]
        print('   IDs', ids[0], '..', ids[-1], '; contiguous:', ids == list(range(ids[0], ids[-1] + 1)))
        for ln, ID, pp, ps in rows:
            total += 1
            cp = sq.poly_binary(P[ID], M)
            cs_full = ''.join(map(str, sq.Sequence(M, poly=P[ID]).window(0, 40)))
            assert cs_full == lfsr(cp, 40)
            cs = cs_full[:28]
            notes = []
            # polynomial
            if pp != cp:
                kind, pos, ch = one_edit(pp, cp)
                if kind:
                    notes.append(f'polynomial {kind} one "{ch}" (digit position {span(pos)} of the correct '
                                 f'{M+1}-digit word, 0 = MSB); printed has {len(pp)} digits')
                else:
                    diff = [i for i in range(min(len(pp), len(cp))) if pp[i] != cp[i]]
                    notes.append(f'polynomial digits differ at {diff}')
                pw = int(pp, 2)
                if len(pp) == M + 1:
                    notes.append('printed word primitive' if sq.is_primitive(pw, M) else 'printed word NOT primitive')
                else:
                    Mp = len(pp) - 1
                    notes.append(f'printed word read as degree {Mp}: '
                                 + ('primitive' if sq.is_primitive(pw, Mp) else 'not primitive'))
            # sequence
            if cs_full.startswith(ps) and len(ps) >= 28:
                if len(ps) != 28:
                    notes.append(f'sequence printed with {len(ps)} bits, all correct (bit(s) 28..{len(ps)-1} beyond the stated 28)')
            else:
                expl = seq_explain(ps, cs_full)
                diff = [i for i in range(min(len(ps), 28)) if ps[i] != cs[i]]
                if expl:
                    notes.append(f'sequence {expl}; printed {len(ps)} bits; vs the correct 28 bits, positions {diff} differ')
                else:
                    notes.append(f'sequence bits differ at positions {diff}; printed {len(ps)} bits')
            # internal consistency of the printed row with the recurrence (docs/conventions.md section 1)
            bad = consistent(pp, ps)
            cons = 'printed seq obeys recurrence with printed poly' if not bad else \
                   f'printed seq violates recurrence with printed poly at windows {bad[:5]}{"..." if len(bad)>5 else ""}'
            if pp != cp:
                badc = consistent(cp, ps)
                cons += '; ' + ('obeys' if not badc else f'violates ({len(badc)} windows)') + ' the correct poly'
            if notes:
                findings.append((tno, ID, f'`{pp}` / `{ps}`', f'`{cp}` / `{cs}`', '; '.join(notes) + ' — ' + cons))
                print(f'   ID {ID:2d} (line {ln}): ' + '; '.join(notes) + ' | ' + cons)
            else:
                exact += 1
                if bad:
                    print(f'   ID {ID:2d}: exact but {cons}')
        seen_ids.setdefault(M, set()).update(r[1] for r in rows)
        obey_count += sum(1 for _, _, pp, ps in rows if not consistent(pp, ps))

    for M, ids in seen_ids.items():
        n = len(sq.primitive_polys(M))
        print(f'degree {M}: IDs missing from the tables:', sorted(set(range(n)) - ids) or 'none',
              '| duplicates/extra:', sorted(ids - set(range(n))) or 'none')
    print(f'rows whose printed sequence obeys the recurrence with the printed polynomial: {obey_count} of {total}')

    # ---- section 3.1 example
    for line in lines:
        m = re.search(r'polynomial\* is ([01]+) \(ID#(\d+) from Table (\d+)\)', line)
        if m:
            w, i = m[1], int(m[2]); M = len(w) - 1
            c = sq.poly_binary(int(sq.primitive_polys(M)[i]), M)
            print(f'\nSection 3.1 example: {w} ID#{i} Table {m[3]} -> computed ID {i} = {c}:',
                  'OK' if c == w else 'MISMATCH')
        m = re.search(r'tables for the 8,9, and 10-bit sequences are given at the end \(([^)]*)\)', line)
        if m:
            print(f'Text cross-reference: "tables ... are given at the end ({m[1]})" -> they are Tables 3-7')

    print('\nimplementation == independent brute force:', impl_ok)
    print(f'{exact} of {total} rows agree exactly (poly and first 28 bits, 28 printed)')
    print('\nFINDINGS')
    for f in findings:
        print(' | '.join(map(str, f)))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog=PROG, description=__doc__.splitlines()[0])
    ap.add_argument('report', metavar='REPORT.txt',
                    help="the report's plain text (Fiala, NRC 2004)")
    a = ap.parse_args(argv)
    try:
        with open(a.report, encoding='utf-8') as f:
            lines = f.read().splitlines()
    except (OSError, UnicodeDecodeError) as e:
        print(f'{PROG}: {a.report}: {e.strerror if isinstance(e, OSError) else e}', file=sys.stderr)
        return 1
    tables = parse_tables(lines)
    if not tables:
        print(f'{PROG}: {a.report}: no table found (a "Marker ID<TAB>Generating Polynomial" '
              'header, tab-separated rows, a "Table N:" caption)', file=sys.stderr)
        return 1
    check(lines, tables)
    return 0


if __name__ == '__main__':
    sys.exit(main())
