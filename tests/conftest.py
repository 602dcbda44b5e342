"""Fixtures and markers shared by several test files."""

import os
import shutil

import pytest

#: glslangValidator (Debian glslang-tools): skips where missing, except under CI (.ci/run
#: installs it), where its absence must not turn the shader validation into a silent pass.
GLSLANG = shutil.which("glslangValidator")
needs_glslang = pytest.mark.skipif(
    GLSLANG is None and not os.environ.get("CI"), reason="glslang-tools not installed"
)


@pytest.fixture(scope="module")
def gl():
    """A headless OpenGL runner (EGL, Mesa llvmpipe). Skips where no EGL driver exists, except
    under CI (CI=true), where a missing driver is a failure rather than a silent pass: .ci/run
    installs Mesa's EGL."""
    from approxlab.export.glrunner import GLRunner

    try:
        runner = GLRunner()
    except Exception as exc:  # moderngl raises plain Exceptions for a missing driver
        if os.environ.get("CI"):
            pytest.fail(f"no headless OpenGL in CI: {exc}")
        pytest.skip(f"no headless OpenGL: {exc}")
    yield runner
    runner.release()
