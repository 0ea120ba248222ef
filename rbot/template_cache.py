"""The templates of a body from a file the user named (never overwritten) or from rbot's cache
(regenerated when stale or damaged), generated (rbot.template_generation) when there are none."""
from __future__ import annotations

import os
import tempfile
from pathlib import Path

from .errors import InputError, TemplateFileError
from .template_generation import generate_templates
from .templates import GENERATOR_REVISION, TemplateConfig, Templates


def load_or_generate(body, config: TemplateConfig | None = None, path=None, progress: bool = False,
                     replace_stale: bool = False) -> Templates:
    """Templates of `body` from the file `path` if it exists, else generated (and saved to `path`).

    A file the user named (replace_stale=False, the default) is never overwritten: if it is
    damaged, or was made for another mesh, other parameters or by an older generator, this raises
    TemplateFileError saying so. A cache file (replace_stale=True, as cached_templates uses) is
    regenerated and replaced in all those cases. config None: TemplateConfig().
    """
    config = TemplateConfig() if config is None else config
    if path is not None:
        from .safefile import check_output_file

        path = Path(path)
        t = _load_current(path, body, config, replace_stale)
        if t is not None:
            return t
        check_output_file(path, what="template file")  # before the minutes of generation, not after
    t = generate_templates(body, config, progress=progress)
    if path is not None:
        t.save(path)
    return t


def _load_current(path: Path, body, config, replace_stale: bool):
    """The templates of the file `path` if it exists and is current for body and config; None if it
    does not exist, or (replace_stale) is damaged or stale; else TemplateFileError."""
    if not path.exists():
        return None
    if path.is_dir():
        raise TemplateFileError(f"{path} is a folder, not a template file")
    try:
        t = Templates.load(path, body=body, config=config)
        if t.generator_revision != GENERATOR_REVISION:
            raise TemplateFileError(
                f"{path} was made by an older template generator (revision {t.generator_revision}, this "
                f"rbot writes {GENERATOR_REVISION}); regenerate it with `rbot precompute`")
        return t
    except TemplateFileError:
        if not replace_stale:
            raise
    return None


def cached_templates(body, config: TemplateConfig | None = None, progress: bool = False) -> Templates:
    """Templates from rbot's cache (default_cache_path), generated and stored there when missing,
    stale or damaged.  An unwritable cache folder is reported on stderr; the templates are still
    returned (generated again next time)."""
    config = TemplateConfig() if config is None else config
    path = default_cache_path(body, config)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        writable = os.access(path.parent, os.W_OK)
    except OSError:
        writable = False
    if not writable:
        if path.is_file():
            try:
                return Templates.load(path, body=body, config=config)
            except TemplateFileError:
                pass
        import sys

        print(f"rbot: warning: cannot write the template cache {path.parent}; templates are generated but not "
              "kept (set RBOT_CACHE to a writable folder)", file=sys.stderr)
        return load_or_generate(body, config, None, progress=progress)
    t = _load_current(path, body, config, replace_stale=True)
    if t is not None:
        return t
    t = generate_templates(body, config, progress=progress)
    try:
        t.save(path)
    except InputError as exc:  # safefile's: the cache file cannot be written (a folder in the way, disk full, ...)
        import sys

        print(f"rbot: warning: {exc}; the templates are not kept (set RBOT_CACHE to a writable folder)",
              file=sys.stderr)
    return t


def default_cache_path(body, config: TemplateConfig) -> Path:
    """Cache file next to nothing in particular: ~/.cache/rbot/<name>-<hash>-<config>.npz."""
    env = os.environ.get("RBOT_CACHE")
    if env:
        root = Path(env)
    else:
        try:
            root = Path.home() / ".cache" / "rbot"
        except RuntimeError:  # no HOME and no password entry
            root = Path(tempfile.gettempdir()) / "rbot-cache"
    c = config
    tag = (f"n{c.n_divides}-p{c.n_points}-r{c.sphere_radius:g}-s{c.image_size}-seed{c.seed}-d{c.n_surface_points}"
           f"-g{GENERATOR_REVISION}")
    return root / f"{body.name}-{body.mesh_hash[:16]}-{tag}.npz"


def body_and_templates(mesh, unit_in_metres=1.0, template_config=None, cache=True, T_body_mesh=None,
                       progress: bool = False):
    """(Body, Templates) from a mesh file path, a trimesh.Trimesh or an rbot.Body. template_config:
    a TemplateConfig or a dict of its fields. cache=True: rbot's cache (~/.cache/rbot or
    $RBOT_CACHE, regenerated when stale); a path: that file, used if it matches, written if
    missing, never overwritten; False: no file."""
    import trimesh

    from .body import Body
    from .templates import TemplateConfig

    if isinstance(mesh, Body):
        body = mesh
    elif isinstance(mesh, trimesh.Trimesh):
        body = Body.from_trimesh(mesh, unit_in_metres, T_body_mesh)
    elif isinstance(mesh, (str, bytes)) or hasattr(mesh, "__fspath__"):
        body = Body.from_file(mesh, unit_in_metres, T_body_mesh)
    else:
        raise InputError(f"mesh must be a mesh file path, a trimesh.Trimesh or an rbot.Body, got {type(mesh).__name__}")
    if template_config is None:
        tcfg = TemplateConfig()
    elif isinstance(template_config, dict):
        tcfg = TemplateConfig.from_dict(template_config)
    elif isinstance(template_config, TemplateConfig):
        tcfg = template_config
    else:
        raise InputError(f"template_config must be a TemplateConfig or a dict of its fields, got "
                         f"{type(template_config).__name__}")
    if cache is True:
        return body, cached_templates(body, tcfg, progress=progress)
    if cache is False or cache is None:
        return body, load_or_generate(body, tcfg, None, progress=progress)
    return body, load_or_generate(body, tcfg, cache, progress=progress)  # the user's file: never overwritten
