"""``hbis.diagnose``: the diagnosis of a dataset folder, release tests or device tests.

The folder's sidecars say which problem it is (``"kind"``: ``"release"`` or ``"device"``,
shared/DATA_FORMAT.md): release tests run the building-level loop
(:func:`hbis.loop.release.diagnose.diagnose_release`), device tests the device loop
(:func:`hbis.loop.device.diagnose_device_dataset`). Both return a result dataclass with
``as_dict()``.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

__all__ = ["diagnose_dataset"]


def diagnose_dataset(folder: str | Path, train: Sequence[str] | None = None, validate: Sequence[str] | None = None,
                     *, seed: int = 1, progress: bool | None = None, **options):
    """Diagnose the tests of ``folder`` (module notes); ``options`` go to the problem's function."""
    from hbis.loop.device import device_sidecars

    kinds = {kind for _, kind in device_sidecars(Path(folder)).values()}
    if "release" in kinds:
        from hbis.loop.release.diagnose import diagnose_release

        return diagnose_release(folder, train, validate, seed=seed, progress=progress, **options)
    from hbis.loop.device import diagnose_device_dataset

    return diagnose_device_dataset(folder, train, validate, seed=seed, progress=progress, **options)
