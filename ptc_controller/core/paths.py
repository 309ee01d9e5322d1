"""Where the installed data files (URDF, config) live.

Order: ``PTC_SHARE_DIR`` (explicit override), the ament index (``AMENT_PREFIX_PATH``), the
running interpreter's prefix (a venv installed with pip), then the source tree.
"""
import os
import sys
from pathlib import Path

PACKAGE = 'ptc_controller'


def _candidates():
    override = os.environ.get('PTC_SHARE_DIR')
    if override:
        yield Path(override)
    yield from _ament_share_dirs()
    yield Path(sys.prefix) / 'share' / PACKAGE
    yield Path(__file__).resolve().parents[2]  # source checkout: urdf/ and config/ at top


def _ament_share_dirs():
    """``share/<package>`` of every AMENT_PREFIX_PATH prefix whose ament index lists it.

    This is what ament_index_python's ``get_package_share_directory`` does (a package is
    installed in a prefix when ``share/ament_index/resource_index/packages/<name>`` exists),
    written out so that the core needs nothing beyond the standard library.
    """
    for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        marker = Path(prefix) / 'share' / 'ament_index' / 'resource_index' / 'packages'
        if prefix and (marker / PACKAGE).is_file():
            yield Path(prefix) / 'share' / PACKAGE


def share_dir() -> Path:
    for cand in _candidates():
        if (cand / 'urdf' / 'youbot.urdf').is_file():
            return cand
    raise FileNotFoundError(
        f'cannot find share/{PACKAGE}/urdf/youbot.urdf: install the package '
        f'(make install) or set AMENT_PREFIX_PATH / PTC_SHARE_DIR')


def urdf_path() -> Path:
    return share_dir() / 'urdf' / 'youbot.urdf'


def config_path(name: str) -> Path:
    """Path of ``config/<name>`` (``name`` may omit the ``.yaml`` suffix)."""
    path = share_dir() / 'config' / name
    if not path.suffix:
        path = path.with_suffix('.yaml')
    return path


def ensure_ament_prefix() -> None:
    """Put this interpreter's prefix on AMENT_PREFIX_PATH (ament_index look-ups need it)."""
    current = [p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    if sys.prefix not in current:
        os.environ['AMENT_PREFIX_PATH'] = os.pathsep.join(current + [sys.prefix])
