"""Whether this machine can build the C kernel: then its tests must run, not skip."""

import os
import shutil
import sysconfig


def compiled_kernel_expected() -> tuple[bool, str]:
    """
    Return (expected, why): True when a C compiler and the Python headers are present.

    setup.py builds ``tracker_planner.offline._ckernel`` as an optional extension,
    so an install on such a machine must have it; a test that finds it missing
    there fails instead of skipping.
    """
    cc = (sysconfig.get_config_var('CC') or 'cc').split()[0]
    compiler = shutil.which(cc) or shutil.which('gcc') or shutil.which('cc')
    header = os.path.join(sysconfig.get_paths()['include'], 'Python.h')
    if not compiler:
        return False, f'no C compiler ({cc}) on PATH'
    if not os.path.exists(header):
        return False, f'no Python headers ({header})'
    return True, f'a C compiler ({compiler}) and the Python headers ({header}) exist'


def require_c_kernel():
    """
    Return the C kernel module; fail where it should be built, skip only where it cannot be.

    This is how CI turns a skipped compiled-kernel test into a failure wherever a
    compiler is present.
    """
    import pytest
    from tracker_planner.geometry import kernels
    ck = kernels.require('c')
    if ck is None:
        expected, why = compiled_kernel_expected()
        if expected:
            pytest.fail(f'the C kernel is not built although {why} '
                        f'({kernels.missing_reason("c")}; pip install -e . builds it)')
        pytest.skip(f'no C kernel can be built here: {why}')
    return ck
