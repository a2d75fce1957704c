"""Preset files, shared by every robot's commands: a controller's tuning as JSON, written by
``fgai tune`` and read by ``--config PATH`` (``fgai table1``, ``fgai panda ...``) and
:func:`load_config`; with them, the checks of a registry name and its options
(:func:`check_controller`, :func:`check_options`) that the sweep and tuning specs share::

    {"controller": "uaic", "plant": "panda", "options": {"kappa_mu": 48.2, "Kp": [...]}, "source": "..."}

or the same as TOML (a ``.toml`` file, read with the standard library's ``tomllib``)::

    controller = "uaic"
    plant = "panda"
    [options]
    kappa_mu = 48.2

The options are registry options: ``make_controller(controller, plant, **options)`` builds
the tuned controller, and they override the registry's preset keyword by keyword.
"""

from __future__ import annotations

import json
import os
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from factorgraph_ai.files import write_json
from factorgraph_ai.models import CONTROLLERS, controller_names, make_controller
from factorgraph_ai.provenance import stamp

from .options import check_plant_settings

__all__ = [
    "SpecError",
    "Config",
    "load_config",
    "write_config",
    "check_controller",
    "check_options",
    "read_small_text",
]

#: the largest spec or preset file read (bytes): a page of TOML or JSON, not a device or data
MAX_SPEC_BYTES = 1 << 20


class SpecError(ValueError):
    """A spec or preset file that cannot run: the message names the field and how to fix it."""


def check_controller(name: Any, plant: str, where: str) -> str:
    """A registry name with a tuning for ``plant``, or a :class:`SpecError` listing the choices."""
    names = controller_names(plant)
    if name not in CONTROLLERS:
        raise SpecError(f"{where}: unknown controller {name!r}; choose from {', '.join(names)}")
    if name not in names:
        raise SpecError(
            f"{where}: controller {name!r} has no tuning for {plant}; choose from {', '.join(names)}"
        )
    return str(name)


def read_small_text(path: str | os.PathLike, what: str, error: type[Exception]) -> str:
    """The UTF-8 text of a small regular file, or ``error`` saying why it is not one (missing,
    a folder, a device or pipe such as /dev/zero, too large, not UTF-8)."""
    path = Path(path)
    if not path.exists():
        raise error(f"{what} {path} does not exist")
    if path.is_dir():
        raise error(f"{what} {path} is a folder; give the file itself")
    if not path.is_file():
        raise error(f"{what} {path} is not a regular file (a device or a pipe); give a text file")
    size = path.stat().st_size
    if size > MAX_SPEC_BYTES:
        raise error(f"{what} {path} is {size} bytes, over the {MAX_SPEC_BYTES}-byte limit of a spec")
    data = path.read_bytes()
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise error(
            f"{what} {path} is not UTF-8 text (byte {exc.start}: {data[exc.start : exc.start + 1]!r})"
        ) from None


def check_options(controller: str, options: Mapping[str, Any], where: str, plant: str | None = None) -> dict:
    """Registry options the controller's constructor takes, or a :class:`SpecError` naming the
    first unknown one and listing the known ones; with ``plant``, every number finite and the
    settings that must agree with the plant (``dt``) checked against it."""
    known = CONTROLLERS[controller].option_names()
    for key in options:
        if key not in known:
            raise SpecError(
                f"{where}: unknown parameter {key!r} for {controller}; it takes {', '.join(known)}"
            )
    if plant is not None:
        check_plant_settings(dict(options), plant, where, error=SpecError)
    return dict(options)


@dataclass(frozen=True)
class Config:
    """A controller's registry name, its plant and the options that tune it."""

    controller: str
    plant: str
    options: dict = field(default_factory=dict)
    source: str = ""

    def build(self, **extra: Any) -> Any:
        """The tuned controller (``extra`` keywords on top, e.g. the Panda's feed-forward)."""
        return make_controller(self.controller, self.plant, **{**self.options, **extra})


def _plain(value: Any) -> Any:
    return np.asarray(value).tolist() if isinstance(value, (np.ndarray, np.generic)) else value


def write_config(path: str | os.PathLike, config: Config) -> Path:
    """Write ``config`` as a preset file (through the atomic writer)."""
    payload = {
        "controller": config.controller,
        "plant": config.plant,
        "options": {k: _plain(v) for k, v in config.options.items()},
        "source": config.source,
    }
    return write_json(path, stamp(payload))  # a result too: where the tuning came from


def _read(path: Path) -> dict:
    if not path.exists():
        raise SpecError(f"--config: preset file {path} does not exist (write one with fgai tune)")
    text = read_small_text(path, "--config: preset file", SpecError)
    try:  # fgai tune writes JSON; a hand-written set of settings is often TOML
        data = tomllib.loads(text) if path.suffix.lower() == ".toml" else json.loads(text)
    except (json.JSONDecodeError, tomllib.TOMLDecodeError) as exc:
        kind = "TOML" if path.suffix.lower() == ".toml" else "JSON"
        raise SpecError(f"--config: preset file {path} is not valid {kind}: {exc}") from None
    if not isinstance(data, dict) or not isinstance(data.get("options", {}), dict):
        raise SpecError(f"--config: {path} must hold an object with controller, plant and options")
    return data


def load_config(path: str | os.PathLike, plant: str | None = None) -> Config:
    """Read a preset file; ``plant`` (if given) must be the file's. Errors name the file and field."""
    path = Path(path)
    data = _read(path)
    for key in ("controller", "plant"):
        if not isinstance(data.get(key), str):
            raise SpecError(f"--config: {path} has no {key} (a name, e.g. 'uaic' / 'panda')")
    if plant is not None and data["plant"] != plant:
        raise SpecError(f"--config: {path} tunes {data['controller']} for {data['plant']}, not for {plant}")
    name = check_controller(data["controller"], data["plant"], f"--config {path}: controller")
    options = check_options(name, data.get("options", {}), f"--config {path}: options", data["plant"])
    return Config(name, data["plant"], options, str(data.get("source", "")))
