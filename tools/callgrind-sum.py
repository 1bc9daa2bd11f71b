#!/usr/bin/env python3
# Usage: python3 tools/callgrind-sum.py CALLGRIND_FILE [REGEX] [N]
"""Sum a callgrind profile by function (inlined code counted in the function it was inlined
into): self and inclusive Ir per function name, and self Ir per source file of the line
(inlined code under the file it came from)."""
import re, sys, collections
path = sys.argv[1]
pat = re.compile(sys.argv[2]) if len(sys.argv) > 2 else None
names = {'fn': {}, 'fl': {}}
def name(kind, s):
    m = re.match(r'\((\d+)\)(?: (.*))?', s)
    if not m: return s
    i, n = m.group(1), m.group(2)
    d = names['fn' if kind in ('fn', 'cfn') else 'fl']
    if n is not None: d[i] = n
    return d.get(i, '?')
selfc = collections.Counter(); incl = collections.Counter(); byfile = collections.Counter()
calls = collections.Counter()
fn = None; curfile = None; pending_call = False; cfn = None
total = 0
with open(path) as f:
    for line in f:
        line = line.rstrip('\n')
        if not line: continue
        c = line[0]
        if c.isdigit() or c in '+-*':
            parts = line.split()
            if len(parts) < 2: continue
            cost = int(parts[1])
            if pending_call:
                if cfn != fn:
                    incl[fn] += cost
                pending_call = False
            else:
                selfc[fn] += cost; incl[fn] += cost; byfile[curfile] += cost; total += cost
            continue
        k, _, v = line.partition('=')
        if k == 'fn': fn = name('fn', v); curfile = curfl
        elif k == 'fl': curfl = name('fl', v); curfile = curfl
        elif k in ('fi', 'fe'): curfile = name('fl', v)
        elif k == 'cfn': cfn = name('fn', v)
        elif k in ('cfl', 'cfi'): name('fl', v)
        elif k == 'calls':
            pending_call = True
            calls[(fn, cfn)] += int(v.split()[0])
print(f"total Ir {total:,}")
print("== inclusive (self) by function ==")
top = int(sys.argv[3]) if len(sys.argv) > 3 else 60
for n, v in [(n, v) for n, v in incl.most_common() if not pat or pat.search(n)][:top]:
    print(f"{v:>14,} {100*v/total:6.2f}%  self {selfc[n]:>13,} {100*selfc[n]/total:6.2f}%  {n[:150]}")
print("== self by source file of the line ==")
for n, v in byfile.most_common(40):
    print(f"{v:>14,} {100*v/total:6.2f}%  {n}")
