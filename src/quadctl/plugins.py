"""Controllers from outside the package: plugin modules and files, and installed packages' entry points.

A plugin is Python code that registers attitude controllers with
:func:`quadctl.controllers.register` when it is imported (the README's
``PD`` is one). quadctl takes plugins three ways:

* ``--plugin MODULE`` (a module on the Python path, e.g. ``mylab.controllers``)
  or ``--plugin FILE.py`` on ``attitude``, ``track``, ``paper``, ``sweep``,
  ``sweep-show`` and ``controllers``; repeatable;
* ``plugins = ["pd.py", "mylab.controllers"]`` at the top of a ``--config``
  file, or in the ``[campaign]`` table of a campaign file; file paths are
  relative to that file;
* an installed package declares an entry point in the group
  :data:`ENTRY_POINT_GROUP`, named after the controller
  (``pd = "mylab.controllers:PD"`` under ``[project.entry-points."quadctl.controllers"]``
  of its pyproject.toml); quadctl lists the name and imports it when the
  name is first used.

A file is imported as the module ``quadctl_plugin_<stem>_<hash>`` (the
hash of its contents), the same name in every process, so that the engine's
disk cache keys a compiled step in a plugin the same way everywhere and an
edited file is a new module. It is imported from a copy of its text, written
once in a private folder of the temporary directory named by that hash, so
that numba's own cache of the functions it compiles is one per version of the
file (its ``__file__`` is still the user's file). Campaign workers need the
plugins too: :func:`quadctl.controllers.registry.plugins_for` lists the
:class:`Plugin` records of the controllers a campaign flies (a file's record
carries its text), and :func:`ensure_loaded` imports them on a worker from
that text (a Dask worker on another machine needs no copy of the file).
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import os
import re
import stat
import sys
import tempfile
import traceback
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from quadctl.errors import ConfigError

#: The entry-point group installed packages declare their controllers in.
ENTRY_POINT_GROUP = "quadctl.controllers"

_PACKAGE = Path(__file__).resolve().parent

_MODULE_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*\Z")


@dataclass(frozen=True)
class Plugin:
    """A loaded plugin: a module by name, or a file (its absolute path, contents' SHA-256 and text)."""

    module: str
    path: str = ""
    sha256: str = ""
    source: str = ""

    @property
    def label(self) -> str:
        """How messages and listings name it: the file's path or the module's name."""
        return self.path or self.module

    def to_json(self) -> dict[str, str]:
        """The record without the text, for manifests and listings."""
        return {"module": self.module, "path": self.path, "sha256": self.sha256}


#: The plugins loaded in this process, by module name.
_LOADED: dict[str, Plugin] = {}


def is_file_spec(spec: str) -> bool:
    """Whether ``spec`` names a file (ends in .py or holds a path separator) rather than a module."""
    return spec.endswith(".py") or "/" in spec or os.sep in spec


def _module_name(stem: str, sha256: str) -> str:
    safe = re.sub(r"\W", "_", stem) or "plugin"
    return f"quadctl_plugin_{safe}_{sha256[:12]}"


def _failure(exc: BaseException, label: str, path: Path | None = None) -> ConfigError:
    """A plugin that raised while imported: one line naming the plugin, the exception and the plugin's line.

    The line is the last of the plugin's own file (``path``) in the traceback, else the last outside
    quadctl. A ConfigError is quadctl refusing what the plugin registers (:func:`quadctl.controllers.register`),
    said as it is; a SystemExit (``sys.exit()`` at import) says so with its code.
    """
    frames = traceback.extract_tb(exc.__traceback__)
    own = [f for f in frames if path is not None and Path(f.filename) == path]
    outside = [f for f in frames if not Path(f.filename).resolve().is_relative_to(_PACKAGE)]
    chosen = own or outside or list(frames)
    frame = chosen[-1] if chosen else None
    where = ""
    if isinstance(exc, SyntaxError) and exc.lineno:
        where = f" (line {exc.lineno})"
    elif frame is not None:
        where = f" ({Path(frame.filename).name}, line {frame.lineno})"
    if isinstance(exc, ConfigError):
        return ConfigError(f"plugin {label}: {exc}{where}")
    if isinstance(exc, SystemExit):
        return ConfigError(f"plugin {label}: importing it called sys.exit({exc.code!r}){where}; a plugin must "
                           "not exit, it registers controllers")
    return ConfigError(f"plugin {label}: importing it raised {type(exc).__name__}: {exc}{where}")


def _exec_file(plugin: Plugin) -> None:
    """Import the plugin file of ``plugin`` from its copy (:func:`_copy_of`) as ``plugin.module`` (kept in
    sys.modules only if it imports cleanly); its ``__file__`` is the user's file when that holds the same
    contents (a plugin may read files beside itself), else the copy."""
    copy = _copy_of(plugin)
    spec = importlib.util.spec_from_file_location(plugin.module, copy)
    if spec is None or spec.loader is None:
        raise ConfigError(f"plugin {plugin.label}: cannot be imported as a Python file")
    mod = importlib.util.module_from_spec(spec)
    if _same_contents(Path(plugin.path), plugin):
        mod.__file__ = plugin.path
    sys.modules[plugin.module] = mod
    try:
        spec.loader.exec_module(mod)
    except (Exception, SystemExit) as exc:  # noqa: BLE001  (the user's code: anything it raises is the plugin's)
        del sys.modules[plugin.module]
        raise _failure(exc, plugin.label, copy) from None


def load_file(path: str | Path) -> Plugin:
    """Import a plugin file (once per process and contents); ConfigError if unreadable or if it raises."""
    from quadctl.files import decode, read_bytes

    p = Path(path).expanduser().resolve()
    if p.suffix != ".py":
        raise ConfigError(f"plugin {path}: expected a Python file ending in .py")
    data = read_bytes(path, "plugin")
    text = decode(data, path, "plugin")
    sha = hashlib.sha256(data).hexdigest()
    module = _module_name(p.stem, sha)
    if module not in _LOADED:
        plugin = Plugin(module=module, path=str(p), sha256=sha, source=text)
        if module not in sys.modules:
            _exec_file(plugin)
        _LOADED[module] = plugin
    return _LOADED[module]


def load_module(name: str) -> Plugin:
    """Import a plugin module by its dotted name; ConfigError if it is not found or raises."""
    if not _MODULE_NAME.match(name):
        raise ConfigError(f"plugin {name!r}: expected a module name (mylab.controllers) or a file ending in .py")
    if name not in _LOADED:
        try:
            importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name is not None and name.startswith(exc.name):
                raise ConfigError(
                    f"plugin {name}: no module of that name on the Python path (give a file as path/to/file.py)"
                ) from None
            raise _failure(exc, name) from None
        except (Exception, SystemExit) as exc:  # noqa: BLE001  (the user's code: anything it raises is the plugin's)
            raise _failure(exc, name) from None
        _LOADED[name] = Plugin(module=name)
    return _LOADED[name]


def load_plugin(spec: str, base_dir: str | Path | None = None) -> Plugin:
    """Load one plugin: a file (relative to ``base_dir``, default the working folder) or a module name."""
    if not isinstance(spec, str) or not spec.strip():
        raise ConfigError(f"plugin {spec!r}: expected a module name or a .py file")
    if is_file_spec(spec):
        p = Path(spec).expanduser()
        return load_file(p if p.is_absolute() or base_dir is None else Path(base_dir) / p)
    return load_module(spec)


def load_plugins(specs: Iterable[str] | None, base_dir: str | Path | None = None) -> tuple[Plugin, ...]:
    """Load every plugin of ``specs`` in order (see :func:`load_plugin`)."""
    return tuple(load_plugin(s, base_dir) for s in (specs or ()))


def plugin_of(cls: type) -> Plugin | None:
    """The loaded plugin that defines the class ``cls``, or None."""
    return _LOADED.get(cls.__module__)


def _private_root() -> Path:
    """This user's folder of plugin copies in the temporary directory; ConfigError if it is not private
    (a link, another user's, writable by others: its files would be imported as this user's code)."""
    root = Path(tempfile.gettempdir()) / f"quadctl-plugins-{os.getuid() if hasattr(os, 'getuid') else 'user'}"
    try:
        root.mkdir(mode=0o700, exist_ok=True)
        st = root.lstat()
    except OSError as exc:
        raise ConfigError(f"{root}: the folder of plugin copies cannot be made ({exc.strerror})") from None
    others = hasattr(os, "getuid") and st.st_uid != os.getuid()
    if not stat.S_ISDIR(st.st_mode) or others or st.st_mode & 0o022:
        raise ConfigError(f"{root}: the folder of plugin copies is a link, another user's or writable by others; "
                          "remove it (quadctl makes it again, private)")
    return root


def _same_contents(path: Path, plugin: Plugin) -> bool:
    """Whether the file ``path`` holds the plugin's text (False if it cannot be read)."""
    try:
        return path.is_file() and path.read_text(encoding="utf-8-sig") == plugin.source
    except (OSError, UnicodeDecodeError):
        return False


def _copy_of(plugin: Plugin) -> Path:
    """The plugin's text as a file of its own, in a private folder per contents' hash, written once.

    A plugin file is imported from its copy, so that numba's cache of the functions it compiles
    (``cache=True``, kept in ``__pycache__`` beside the source) is one per version of the file: an
    edited file never reads the cache of an earlier version (whose index names that version's module,
    and failed to load). A worker that does not see the file needs the copy anyway.
    """
    folder = _private_root() / plugin.sha256
    target = folder / (Path(plugin.path).name or "plugin.py")
    if not (not target.is_symlink() and _same_contents(target, plugin)):
        folder.mkdir(mode=0o700, exist_ok=True)
        tmp = folder / f".{target.name}.{os.getpid()}.tmp"
        tmp.write_text(plugin.source, encoding="utf-8")
        os.replace(tmp, target)
    return target


def ensure_loaded(plugins: Sequence[Plugin]) -> None:
    """On a worker: import each plugin not yet imported here (a file from the text its record carries)."""
    for plugin in plugins:
        if plugin.module in sys.modules:
            _LOADED.setdefault(plugin.module, plugin)
            continue
        if not plugin.path:
            load_module(plugin.module)
            continue
        _exec_file(plugin)
        _LOADED[plugin.module] = plugin


def entry_points() -> dict[str, Any]:
    """The installed packages' controller entry points, by controller name."""
    from importlib.metadata import entry_points as eps

    return {ep.name: ep for ep in eps(group=ENTRY_POINT_GROUP)}


__all__ = [
    "ENTRY_POINT_GROUP",
    "Plugin",
    "ensure_loaded",
    "entry_points",
    "is_file_spec",
    "load_file",
    "load_module",
    "load_plugin",
    "load_plugins",
    "plugin_of",
]
