"""`python -m iisph sweep FILE --out DIR [...]`: the sweep engine's command line, which
`iisph sweep` runs (iisph.sweep.main)."""

import sys

from .sweep import main

if __name__ == "__main__":
    if sys.argv[1:2] != ["sweep"]:
        print("usage: python -m iisph sweep FILE [--out DIR] [--scheduler ADDRESS] [--workers N] [--retries N]", file=sys.stderr)
        sys.exit(2)
    sys.exit(main(sys.argv[2:]))
