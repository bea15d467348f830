"""Controllers of one's own: ``FILE.py:FACTORY`` or ``package.module:FACTORY``.

A plug-in is a factory, a callable that returns a :class:`controllers.Controller`. Every
command that takes ``--controller`` accepts such a spec beside the built-in kinds::

    pm-mujoco rollout --controller my_pd.py:make
    pm-mujoco compare --controller mylab.controllers:make_pd

The factory is called with the keywords it accepts among :data:`FACTORY_KEYWORDS`:
``dt_s`` (the control period [s]), ``model`` (the controller's
:class:`~pm_mujoco.core.params.MuscleParams`), ``pressure_limits_pa`` ((min, max) [Pa]) and
``rig`` (the :class:`~pm_mujoco.core.rig_profile.Rig` the loop runs on, ``None`` for the
ideal loop); a factory with ``**kwargs`` gets them all, one without parameters none.

Tunable gains: a factory may carry an attribute ``TUNABLE_GAINS``, a dict of gain name to
``(low, high)`` bounds; it is then also called with gains by name (``factory(kp=..., ...)``),
and ``pm-mujoco tune`` can search them. Gains given to a factory without that attribute, or
of a name it does not list, are refused. A controller
whose class defines a law function (:attr:`controllers.Controller.law`) runs in batches,
sweeps and the stability map like the built-ins; one that only overrides ``compute()``
runs one lane at a time (:func:`has_law` tells which).

Errors are :class:`PluginError`, a ``ValueError`` with one line that names the file or
module, the attribute, or what the object lacks; the command line prints it and exits 2.
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import inspect
import sys
from collections.abc import Callable
from pathlib import Path

from pm_mujoco.core.errors import ParameterError

from .base import Controller, has_law

__all__ = [
    "FACTORY_KEYWORDS",
    "PluginError",
    "has_law",
    "is_plugin_spec",
    "load_factory",
    "make_plugin",
    "tunable_gains",
]

#: Keywords a factory may accept; it is given those it names.
FACTORY_KEYWORDS = ("dt_s", "model", "pressure_limits_pa", "rig")


class PluginError(ValueError):
    """A controller spec that cannot be loaded or does not give a controller (one line)."""


def is_plugin_spec(text: str) -> bool:
    """True for ``FILE.py:FACTORY`` or ``module:FACTORY`` (a ``:`` in it), False for a built-in kind."""
    return isinstance(text, str) and ":" in text


def _split(spec: str) -> tuple[str, str]:
    if not isinstance(spec, str) or ":" not in spec:
        raise PluginError(f"controller {spec!r}: expected FILE.py:FACTORY or package.module:FACTORY")
    where, _, attribute = spec.rpartition(":")
    if not where or not attribute.isidentifier():
        raise PluginError(
            f"controller {spec!r}: expected FILE.py:FACTORY or package.module:FACTORY, with FACTORY a Python name"
        )
    return where, attribute


def _short(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0]}" if text else type(exc).__name__


def _load_file(path_text: str):
    path = Path(path_text).expanduser()
    if not path.is_file():
        raise PluginError(f"controller file {path_text!r} does not exist")
    resolved = path.resolve()
    digest = hashlib.sha256(str(resolved).encode()).hexdigest()[:12]
    name = f"pm_mujoco_plugin_{resolved.stem}_{digest}"
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, resolved)
    if spec is None or spec.loader is None:  # pragma: no cover - a regular file always has a loader
        raise PluginError(f"controller file {path_text!r} cannot be imported as Python")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # so that classes defined there pickle and deepcopy
    try:
        spec.loader.exec_module(module)
    except Exception as exc:
        del sys.modules[name]
        raise PluginError(f"controller file {path_text!r} failed to import: {_short(exc)}") from None
    return module


def _load_module(name: str):
    try:
        return importlib.import_module(name)
    except ModuleNotFoundError as exc:
        if exc.name and name.startswith(exc.name):
            raise PluginError(f"controller module {name!r} is not installed or not on the path") from None
        raise PluginError(f"controller module {name!r} failed to import: {_short(exc)}") from None
    except Exception as exc:
        raise PluginError(f"controller module {name!r} failed to import: {_short(exc)}") from None


def load_factory(spec: str) -> Callable[..., Controller]:
    """The factory that ``spec`` names.

    Parameters
    ----------
    spec : str
        ``path/to/file.py:factory`` (a file, when the part before the last ``:`` ends in
        ``.py`` or contains a path separator) or ``package.module:factory`` (an importable
        module).

    Raises
    ------
    PluginError
        A malformed spec, a missing file or module, one that fails to import, a missing
        attribute, or an attribute that is not callable.
    """
    where, attribute = _split(spec)
    is_file = where.endswith(".py") or "/" in where or "\\" in where
    module = _load_file(where) if is_file else _load_module(where)
    what = f"controller file {where!r}" if is_file else f"controller module {where!r}"
    if not hasattr(module, attribute):
        raise PluginError(f"{what} has no attribute {attribute!r}")
    factory = getattr(module, attribute)
    if not callable(factory):
        raise PluginError(f"{what}: {attribute!r} is a {type(factory).__name__}, not a callable factory")
    return factory


def _accepted(factory: Callable, offered: dict) -> dict:
    try:
        signature = inspect.signature(factory)
    except (TypeError, ValueError):  # pragma: no cover - builtins without a signature
        return {}
    params = signature.parameters.values()
    if any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params):
        return dict(offered)
    names = {p.name for p in params if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)}
    return {k: v for k, v in offered.items() if k in names}


def tunable_gains(spec: str) -> dict[str, tuple[float, float]]:
    """The ``TUNABLE_GAINS`` a plug-in's factory declares (gain name -> (low, high)); empty if none.

    Raises
    ------
    PluginError
        As :func:`load_factory`, or when ``TUNABLE_GAINS`` is not a dict of name to a
        ``(low, high)`` pair with ``0 < low < high`` (finite).
    """
    declared = getattr(load_factory(spec), "TUNABLE_GAINS", None)
    if declared is None:
        return {}
    ok = isinstance(declared, dict) and declared
    out: dict[str, tuple[float, float]] = {}
    for key, bounds in declared.items() if ok else ():
        try:
            low, high = (float(b) for b in bounds)
        except (TypeError, ValueError):
            ok = False
            break
        if not (isinstance(key, str) and 0.0 < low < high < float("inf")):
            ok = False
            break
        out[key] = (low, high)
    if not ok:
        raise PluginError(
            f"controller {spec!r}: TUNABLE_GAINS must be a dict of gain name to (low, high), 0 < low < high"
        )
    return out


def make_plugin(spec: str, gains: dict[str, float] | None = None, **offered) -> Controller:
    """Build the controller of a plug-in spec.

    Parameters
    ----------
    spec : str
        See :func:`load_factory`.
    gains : dict of str to float, optional
        Gains by name, among the factory's ``TUNABLE_GAINS``.
    **offered
        Values of :data:`FACTORY_KEYWORDS` (``dt_s`` [s], ``model``, ``pressure_limits_pa``
        [Pa], ``rig``); the factory is given those its signature names.

    Raises
    ------
    PluginError
        As :func:`load_factory`; also when the factory raises or returns something that is
        not a :class:`controllers.Controller`.
    """
    unknown = sorted(set(offered) - set(FACTORY_KEYWORDS))
    if unknown:
        raise ParameterError("offered", f"unknown factory keywords {unknown}; known: {list(FACTORY_KEYWORDS)}")
    factory = load_factory(spec)
    keywords = _accepted(factory, offered)
    if gains:
        declared = tunable_gains(spec)
        unknown = sorted(set(gains) - set(declared))
        if not declared:
            raise PluginError(f"controller {spec!r}: its factory declares no TUNABLE_GAINS, so it takes no gains")
        if unknown:
            raise PluginError(f"controller {spec!r}: unknown gains {unknown}; it declares {sorted(declared)}")
        keywords.update(gains)
    try:
        controller = factory(**keywords)
    except Exception as exc:
        raise PluginError(f"controller {spec!r}: the factory raised {_short(exc)}") from None
    if not isinstance(controller, Controller):
        raise PluginError(
            f"controller {spec!r}: the factory returned a {type(controller).__name__}, not a controllers.Controller"
        )
    return controller
