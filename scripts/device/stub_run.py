"""Run a script with the modules its timed code does not use stubbed, because the `device` image lacks
them: OpenCV (hand motions are precomputed) and the MCAP stack (no recording is read).

    python3 scripts/device/stub_run.py benchmarks/hfm_speed.py --inputs flip.npz --device cuda

Other device drivers import :func:`stub` for their own list (``kp_paper.py``: Open3D alone).
"""
import importlib.abc
import importlib.machinery
import runpy
import sys
import types

STUB = ("cv2", "mcap", "mcap_protobuf", "mcap_ros2", "foxglove_schemas_protobuf", "foxglove", "google.protobuf", "open3d", "pybullet")


class _Any(type):
    def __getattr__(cls, name):
        return _Any(name, (), {})

    def __call__(cls, *a, **k):
        return _Any("obj", (), {})


class _Stub(types.ModuleType):
    __path__ = []

    def __getattr__(self, name):
        if name.startswith("__"):
            raise AttributeError(name)
        return _Any(name, (), {})


class _Finder(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    def __init__(self, names=STUB):
        self.names = tuple(names)

    def find_spec(self, name, path=None, target=None):
        if any(name == s or name.startswith(s + ".") for s in self.names) or (name == "google" and "google.protobuf" in self.names):
            return importlib.machinery.ModuleSpec(name, self, is_package=True)
        return None

    def create_module(self, spec):
        return _Stub(spec.name)

    def exec_module(self, module):
        pass


def stub(names=STUB) -> None:
    """Make ``import NAME`` (and its submodules) give an inert stand-in for each of ``names``."""
    sys.meta_path.insert(0, _Finder(names))


if __name__ == "__main__":
    stub()
    sys.argv = sys.argv[1:]
    runpy.run_path(sys.argv[0], run_name="__main__")
