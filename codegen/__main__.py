"""``python -m codegen [OUT_DIR]``: derive the kinematics and write the kernels.

Re-executes itself with ``PYTHONHASHSEED=0`` so that SymPy's set orderings, and so the emitted
files, are the same on every run.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

PINNED_SYMPY = "1.14.0"


def main(argv: list[str]) -> int:
    if os.environ.get("PYTHONHASHSEED") != "0":
        env = dict(os.environ, PYTHONHASHSEED="0")
        os.execvpe(sys.executable, [sys.executable, "-m", "codegen", *argv], env)
    import sympy

    if sympy.__version__ != PINNED_SYMPY:
        print(f"error: generation is pinned to SymPy {PINNED_SYMPY}, found {sympy.__version__} "
              f"(pip install sympy=={PINNED_SYMPY})", file=sys.stderr)
        return 2
    from codegen.derive import derive
    from codegen.emit import emit_all

    here = Path(__file__).resolve().parent
    out = Path(argv[0]) if argv else here.parent / "src" / "prps_generated"
    for path in emit_all(derive(), out, here):
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
