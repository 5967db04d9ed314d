"""`import mavsdk` for MAVSDK-Python's example scripts, served by the gRPC wrapper (pip package mavsdk-grpc,
import name mavsdk_grpc). Put the folder that holds this package first on PYTHONPATH; the examples then run
unchanged (`from mavsdk import System`, `from mavsdk.offboard import ...`) and this name shadows the native
4.x binding for that process only.

Every submodule of mavsdk_grpc is registered under mavsdk.<name> as the same module object, so classes and
exceptions are identical whichever name a script uses (`except OffboardError` catches what System raises).
"""

import importlib
import pkgutil
import sys

import mavsdk_grpc as _grpc

for _info in pkgutil.iter_modules(_grpc.__path__):
    if _info.name.startswith("_"):
        continue
    try:
        sys.modules[f"{__name__}.{_info.name}"] = importlib.import_module(f"mavsdk_grpc.{_info.name}")
    except ImportError:  # a plugin whose generated code needs something absent: leave it out
        pass

sys.modules[__name__] = _grpc
