import os
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
MESHES = ROOT / "meshes"
SHARED_MESHES = ROOT.parent / "shared" / "data" / "meshes"


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


@pytest.fixture(scope="session")
def shared_meshes():
    if not SHARED_MESHES.is_dir():
        pytest.skip("../shared/data/meshes is not present (only in the developers' checkout)")
    return SHARED_MESHES


def osmesa_available() -> bool:
    import ctypes.util

    return ctypes.util.find_library("OSMesa") is not None


requires_render = pytest.mark.skipif(not osmesa_available(), reason="OSMesa (libosmesa6) is not installed")


@pytest.fixture(autouse=True, scope="session")
def _cache_dir(tmp_path_factory):
    os.environ["RBOT_CACHE"] = str(tmp_path_factory.mktemp("rbot-cache"))


@pytest.fixture(scope="session")
def templates_cache():
    """Session cache of (body, templates) at n_divides=3 (642 views), keyed by mesh name."""
    from rbot import Body
    from rbot.templates import TemplateConfig, generate_templates

    store = {}

    def get(name, path=None, T_body_mesh=None, n_divides=3, n_points=200):
        key = (name, n_divides, n_points)
        if key not in store:
            body = Body.from_file(path or MESHES / f"{name}.obj", 1.0, T_body_mesh=T_body_mesh, name=name)
            store[key] = (body, generate_templates(body, TemplateConfig(n_divides=n_divides, n_points=n_points)))
        return store[key]

    return get
