"""Writes the API pages (``docs/api/*.rst``) from the package itself at build time.

Every public object is documented once, under the name users import it by: a name a package
lists in ``__all__`` lives on that package's page (``torchrl_hvac.transforms.SensorFault``, not
``torchrl_hvac.transforms.faults.SensorFault``); what a submodule defines and no package
re-exports lives in that submodule's section of its package's page. ``documented_name`` maps
the other spellings of a documented object (where it is defined, a package that re-exports it)
to that name, so ``conf.py`` links a cross-reference or a type hint in any spelling to the one
entry.
"""

import importlib
import inspect
import pkgutil
from pathlib import Path

# The pages, in the order of the API index. A package's page also covers its submodules.
PAGES = [
    "torchrl_hvac",
    "torchrl_hvac.envs",
    "torchrl_hvac.transforms",
    "torchrl_hvac.trainers",
    "torchrl_hvac.control",
    "torchrl_hvac.evaluation",
    "torchrl_hvac.modules",
    "torchrl_hvac.configs",
    "torchrl_hvac.keys",
    "torchrl_hvac.distributed",
    "torchrl_hvac.pretrained",
    "torchrl_hvac.gym_ids",
    "torchrl_hvac.cli",
]


def _exports(module) -> list[str]:
    return list(getattr(module, "__all__", []))


def _submodules(package) -> list[str]:
    if not hasattr(package, "__path__"):
        return []
    return [
        f"{package.__name__}.{info.name}"
        for info in pkgutil.iter_modules(package.__path__)
        if not info.name.startswith("_") and not info.ispkg
    ]


def canonical_name(obj) -> str | None:
    """The documented name of a package object: the innermost package on the path of its
    defining module that lists it in ``__all__``, else where it is defined."""
    module = getattr(obj, "__module__", None)
    name = getattr(obj, "__qualname__", None)
    if not module or not name or not module.startswith("torchrl_hvac"):
        return None
    parts = module.split(".")
    for depth in range(len(parts) - 1, 0, -1):
        package = importlib.import_module(".".join(parts[:depth]))
        if name in _exports(package) and getattr(package, name, None) is obj:
            return f"{package.__name__}.{name}"
    return f"{module}.{name}"


def _directive(obj) -> str:
    return "autoclass" if inspect.isclass(obj) else "autofunction"


def _title(text: str, underline: str) -> list[str]:
    return [text, underline * len(text), ""]


def _page(name: str) -> str:
    module = importlib.import_module(name)
    lines = _title(f"``{name}``", "=")
    if not hasattr(module, "__path__"):
        return "\n".join(lines + [f".. automodule:: {name}", "   :members:", ""])
    lines += [f".. automodule:: {name}", ""]
    exports = [e for e in _exports(module) if not e.startswith("__")]
    # Classes and functions are documented here; a constant keeps its entry (and its ``#:``
    # comment) in the module that defines it, and is listed here with a link.
    code = [e for e in exports if hasattr(getattr(module, e), "__qualname__")]
    constants = {e: _defining_module(module, e) for e in exports if e not in code}
    if code:
        lines += [f".. currentmodule:: {name}", "", ".. autosummary::", ""]
        lines += [f"   {export}" for export in code] + [""]
        elsewhere = []
        for export in code:
            obj = getattr(module, export)
            documented = canonical_name(obj)
            if documented in (None, f"{name}.{export}"):
                lines += [f".. {_directive(obj)}:: {name}.{export}"]
                lines += ["   :members:", ""] if inspect.isclass(obj) else [""]
            else:
                elsewhere.append(f":obj:`~{documented}`")
        if elsewhere:
            lines += ["Also importable from here: " + ", ".join(elsewhere) + ".", ""]
    if constants:
        links = [f":data:`~{where}.{c}`" if where else f"``{c}``" for c, where in constants.items()]
        lines += ["Constants: " + ", ".join(links) + ".", ""]
    for sub_name in [s for s in _submodules(module) if s not in PAGES]:
        sub = importlib.import_module(sub_name)
        here = {id(getattr(module, e)) for e in code}
        skip = sorted(
            attr for attr, obj in vars(sub).items()
            if id(obj) in here
            or (getattr(obj, "__module__", None) == sub_name
                and canonical_name(obj) != f"{sub_name}.{attr}")
        )
        lines += _title(f"``{sub_name}``", "-")
        lines += [f".. automodule:: {sub_name}", "   :members:"]
        if skip:
            lines += ["   :exclude-members: " + ", ".join(skip)]
        lines += [""]
    return "\n".join(lines)


def _defining_module(package, name: str) -> str | None:
    """The submodule of ``package`` that assigns the constant ``name`` (the one holding the
    same object that was not imported into it), if any."""
    value = getattr(package, name)
    for sub_name in _submodules(package):
        source = inspect.getsource(importlib.import_module(sub_name))
        if getattr(importlib.import_module(sub_name), name, None) is value and (
            f"\n{name} = " in source or f"\n{name}: " in source
        ):
            return sub_name
    return None


def _index() -> str:
    lines = _title("API reference", "=")
    lines += [
        "Each page documents a package under the names users import from it "
        "(``from torchrl_hvac.transforms import SensorFault``), then the helpers its modules "
        "define. Training code is imported from the :mod:`torchrl_hvac.trainers` submodules.",
        "",
        ".. autosummary::",
        "",
    ]
    lines += [f"   {name}" for name in PAGES]
    lines += ["", ".. toctree::", "   :hidden:", ""]
    lines += [f"   api/{name}" for name in PAGES] + [""]
    return "\n".join(lines)


def _write(path: Path, text: str) -> None:
    if not path.is_file() or path.read_text() != text:
        path.write_text(text)


def write(srcdir: Path) -> None:
    """Writes ``api.rst`` and one page per entry of :data:`PAGES` under ``srcdir/api``."""
    (srcdir / "api").mkdir(exist_ok=True)
    _write(srcdir / "api.rst", _index())
    for name in PAGES:
        _write(srcdir / "api" / f"{name}.rst", _page(name))


def _lookup(target: str):
    """The object ``target`` names and the dotted path of the attribute chain after its
    module, or ``(None, "")``."""
    parts = target.split(".")
    for depth in range(len(parts) - 1, 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:depth]))
        except ImportError:
            continue
        chain = parts[depth:]
        for part in chain:
            obj = getattr(obj, part, None)
            if obj is None:
                return None, ""
        return obj, ".".join(chain)
    return None, ""


def documented_name(target: str) -> str | None:
    """The name under which the package object ``target`` (any spelling) is documented."""
    if not target.startswith("torchrl_hvac."):
        return None
    obj, chain = _lookup(target)
    if obj is None:
        return None
    head, _, member = chain.partition(".")
    owner = getattr(importlib.import_module(target[: -len(chain) - 1]), head)
    name = canonical_name(owner)
    if name is None:
        return None
    return f"{name}.{member}" if member else name
