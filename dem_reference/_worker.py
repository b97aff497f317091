"""Worker process: run one LAMMPS deck through the Python module (see `_engine.run_deck`)."""

from __future__ import annotations

import sys

from ._engine import load_lammps


def main(argv: list[str]) -> int:
    deck, log = argv
    lmp = load_lammps()(cmdargs=["-log", log, "-screen", "none", "-nocite"])
    try:
        lmp.file(deck)
    except Exception as exc:  # LAMMPS raises a bare Exception carrying its message
        print(f"LAMMPS {exc}".replace("\n", " | "), file=sys.stderr)
        return 3
    finally:
        lmp.close()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
