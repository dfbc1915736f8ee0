"""Scenario files (TOML, INTERFACES.md) and the built-in paper scenarios."""

from __future__ import annotations

import tomllib
from importlib import resources
from pathlib import Path

from contact_modes import Scenario, ScenarioError

_PKG = "rrt_inhand.scenarios"


def builtin_scenarios() -> dict[str, str]:
    """Built-in scenario names mapped to their one-line descriptions."""
    out = {}
    for f in sorted(resources.files(_PKG).iterdir(), key=lambda p: p.name):
        if f.name.endswith(".toml"):
            with f.open("rb") as fh:
                d = tomllib.load(fh)
            out[f.name[:-5]] = str(d.get("description", ""))
    return out


def _read_builtin(name: str) -> dict:
    f = resources.files(_PKG) / f"{name}.toml"
    with f.open("rb") as fh:
        return tomllib.load(fh)


def load_scenario_dict(path_or_name: str | Path) -> dict:
    """The raw TOML table of a scenario file or built-in scenario name."""
    p = Path(path_or_name)
    if p.suffix != ".toml" and not p.exists():
        names = builtin_scenarios()
        if str(path_or_name) in names:
            return _read_builtin(str(path_or_name))
        raise ScenarioError("(scenario)", str(path_or_name),
                            f"a .toml file or a built-in name: {', '.join(names)}")
    try:
        with p.open("rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise ScenarioError("(file)", str(p), "an existing scenario file") from None
    except IsADirectoryError:
        raise ScenarioError("(file)", str(p), "a file, not a directory") from None
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError("(file)", str(p), f"valid TOML ({exc})") from None
    except UnicodeDecodeError:
        raise ScenarioError("(file)", str(p), "a UTF-8 text file") from None


def load_scenario(path_or_name: str | Path) -> Scenario:
    """Read and validate a scenario (a TOML path or a built-in name, see ``rrt-inhand scenarios``).

    Raises :class:`ScenarioError` naming the offending key.
    """
    return Scenario.from_dict(load_scenario_dict(path_or_name))


def scenario_from_dict(d: dict) -> Scenario:
    """Validate a scenario given as its TOML-shaped dict (e.g. embedded in a plan)."""
    return Scenario.from_dict(d)
