"""Codemod: subscripts of the configuration to attribute reads.

    python tools/codemod_cfg_attrs.py [--names cfg,base,...] FILE...

rewrites a subscript chain such as ``cfg["loop"]["period_s"]`` as
``cfg.loop.period_s`` wherever the chain is a key path of the
schema (furuta_rt.config.SCHEMA) and the variable's name is one of
``--names`` (default: names that hold a whole config in this code base).
``--section VAR=dotted.path`` also rewrites a variable holding a section
(``--section s=controller.fl``: ``s["kp"]`` as ``s.kp``).  It prints what it
changed.  ``--mypy [PATH...]`` then runs mypy and rewrites each subscript it
reports on a config section ("Value of type ControllerFl is not
indexable"), by its column; run it until it fixes nothing.  The rest is by
hand: dynamic keys, dict merges ({**cfg, ...}) and deep-copy-and-mutate,
which become config.replace(cfg, {dotted: value}).
Kept for the merge of branches written against the dict config.
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path
from typing import Any, Dict, List

from furuta_rt.config.schema import SCHEMA

NAMES = (
    "cfg|base|config|xcfg|cfg2|cfg3|cfg4|new|old|new_cfg|sim|rig|board|real|fine|emu|"
    "plus|minus|unset|calibrated|up|frag|lqg|ref_cfg|self\\.cfg|sup\\.cfg|self\\._cfg|"
    "self\\.base|p_cfg|pcfg|point_cfg"
)
_SUB = re.compile(r"""\[\s*["']([A-Za-z_][A-Za-z0-9_]*)["']\s*\]""")


def _node(path: List[str]) -> Any:
    node: Any = SCHEMA
    for p in path:
        if not isinstance(node, dict) or p not in node:
            return None
        node = node[p]
    return node


def rewrite(text: str, names: str, sections: Dict[str, str]) -> str:
    pat = re.compile(r"(?<![\w.])(" + names + r")((?:" + _SUB.pattern + r")+)")

    def repl(m: re.Match[str]) -> str:
        var, chain = m.group(1), m.group(2)
        keys = _SUB.findall(chain)
        base = sections.get(var, "")
        prefix = base.split(".") if base else []
        done: List[str] = []
        for k in keys:
            if _node(prefix + done + [k]) is None:
                break
            done.append(k)
            if not isinstance(_node(prefix + done), dict):
                break  # a value: a further subscript indexes it
        if not done:
            return m.group(0)
        rest = "".join(f'["{k}"]' for k in keys[len(done) :])
        return var + "".join("." + k for k in done) + rest

    return pat.sub(repl, text)


_MYPY_ERR = re.compile(r'(.+?):(\d+):(\d+): error: Value of type "([A-Z]\w*)" is not indexable')
_AT_COLUMN = re.compile(r"^((?:[\w.]+|\([^()]*\))(?:\([^()]*\)(?:\.\w+)*)*)" + _SUB.pattern)


def fix_by_mypy(paths: List[str]) -> int:
    """Rewrite the subscripts mypy reports on a config section; how many."""
    import subprocess
    from collections import defaultdict

    cmd = [sys.executable, "-m", "mypy", "--show-column-numbers", "--no-error-summary", *paths]
    out = subprocess.run(cmd, capture_output=True, text=True).stdout
    errs: Dict[str, set] = defaultdict(set)
    for line in out.splitlines():
        m = _MYPY_ERR.match(line)
        if m:
            errs[m.group(1)].add((int(m.group(2)), int(m.group(3))))
    n = 0
    for f, locs in errs.items():
        lines = Path(f).read_text().split("\n")
        for ln, col in sorted(locs, key=lambda x: (x[0], -x[1])):
            s, rest = lines[ln - 1], lines[ln - 1][col - 1 :]
            m = _AT_COLUMN.match(rest)
            if m:
                lines[ln - 1] = s[: col - 1] + m.group(1) + "." + m.group(2) + rest[m.end() :]
                n += 1
            else:
                print(f"{f}:{ln}:{col}: by hand: {rest[:60]}")
        Path(f).write_text("\n".join(lines))
    print(f"fixed {n}")
    return n


def main(argv: List[str]) -> int:
    if argv[:1] == ["--mypy"]:
        fix_by_mypy(argv[1:])
        return 0
    ap = argparse.ArgumentParser()
    ap.add_argument("--names", default=NAMES, help="regex alternatives of config variables")
    ap.add_argument("--section", action="append", default=[], help="VAR=dotted.section")
    ap.add_argument("files", nargs="+")
    a = ap.parse_args(argv)
    sections = dict(s.split("=", 1) for s in a.section)
    names = a.names + "".join("|" + re.escape(v) for v in sections)
    for f in a.files:
        p = Path(f)
        old = p.read_text()
        new = rewrite(old, names, sections)
        if new != old:
            p.write_text(new)
            n = sum(1 for x, y in zip(old.splitlines(), new.splitlines()) if x != y)
            print(f"{f}: {n} lines")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
