"""Where the package's data lives: the avatar model, shipped gestures, default configs.

Resources are found from the package, never from the working directory: an installed wheel carries
``avatar_model/`` inside ``retarget/``; a source checkout has it at the repository root.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

from retarget.exceptions import ConfigError, RetargetError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

_PACKAGE_DIR = Path(__file__).resolve().parent


def avatar_model_dir() -> Path:
    """The folder holding ``avatar.xml`` and ``avatar.toml``.

    Raises:
        RetargetError: neither the wheel's nor the checkout's copy exists.
    """
    candidates = (_PACKAGE_DIR / "avatar_model", _PACKAGE_DIR.parents[1] / "avatar_model")
    for candidate in candidates:
        if (candidate / "avatar.toml").is_file():
            return candidate
    raise RetargetError(
        "the avatar model is missing: looked for avatar.toml in "
        + ", ".join(str(c) for c in candidates)
        + "; reinstall the package"
    )


def load_toml(path: Path) -> dict[str, Any]:
    """Read a TOML file, turning syntax errors into a :class:`ConfigError` naming the file."""
    try:
        with open(path, "rb") as f:
            return tomllib.load(f)
    except FileNotFoundError as err:
        raise ConfigError(f"config file not found: {path}") from err
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"{path}: malformed TOML: {err}") from err
