"""Fixtures shared by several test files."""

import os

import pytest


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
