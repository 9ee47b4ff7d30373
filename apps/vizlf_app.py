"""The vizlf viewer's Qt entry point: ``python apps/vizlf_app.py [SCENE]``.

Same as ``vizlf app [SCENE]`` (bundled scene name or a .toml path; the
default scene without an argument).
"""

import sys
from pathlib import Path

# Run from a checkout without installing: the package sits beside apps/.
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from vizlf.cli import main  # noqa: E402

if __name__ == "__main__":
    sys.exit(main(["app", *sys.argv[1:]]))
