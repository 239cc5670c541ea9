"""Yes/no values from the environment, read one way by the renderer and the service alike."""

from __future__ import annotations

from collections.abc import Mapping

TRUE_WORDS = ("1", "true", "yes", "on")
FALSE_WORDS = ("0", "false", "no", "off")


class EnvError(ValueError):
    """An environment variable whose value cannot mean what its name asks for."""


def parse_flag(name: str, text: str) -> bool:
    """`text` as a yes/no value; anything but the listed words is refused, so that a typo
    (`ture`, `enabled`) does not silently mean no."""
    word = text.strip().lower()
    if word in TRUE_WORDS:
        return True
    if word in FALSE_WORDS:
        return False
    raise EnvError(
        f"{name}={text!r} is not a yes/no value: use one of {', '.join(TRUE_WORDS)} "
        f"or {', '.join(FALSE_WORDS)}"
    )


def env_flag(name: str, environ: Mapping[str, str], default: bool = False) -> bool:
    """The variable's yes/no value; unset or empty gives the default."""
    text = environ.get(name, "")
    return default if not text.strip() else parse_flag(name, text)
