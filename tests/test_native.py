"""What ``-march=native`` means (``mesg.native``): the target's digest and its vector
width, read from the compiler's target description, else from the processor's flags."""

from __future__ import annotations

import subprocess

import pytest

from mesg import native

GCC_AVX2 = """The following options are target specific:
  -march=                     		znver3
  -mavx                       		[enabled]
  -mavx2                      		[enabled]
  -mavx512f                   		[disabled]
"""


def _answer(stdout: str, returncode: int = 0):
    def run(*args, **kwargs):
        return subprocess.CompletedProcess(args, returncode, stdout=stdout, stderr="")
    return run


@pytest.mark.parametrize(("text", "doubles"), [
    (GCC_AVX2, 4),
    (GCC_AVX2.replace("-mavx512f                   \t\t[disabled]",
                      "-mavx512f                   \t\t[enabled]"), 8),
    (GCC_AVX2.replace("[enabled]", "[disabled]"), 2),
])
def test_the_width_is_read_from_the_compiler(text, doubles, monkeypatch):
    monkeypatch.setattr(native, "_NATIVE_TARGETS", {})
    monkeypatch.setattr(native.subprocess, "run", _answer(text))
    assert native.native_doubles("cc") == doubles
    # the digest is of the whole description, as before the width was read from it
    assert native.native_target("cc") == native._describe_target("cc")[0]
    assert len(native.native_target("cc")) == 64


@pytest.mark.parametrize(("flags", "doubles"), [
    ("flags\t\t: fpu sse2 avx avx2 fma\n", 4),
    ("flags\t\t: fpu sse2 avx avx2 avx512f avx512dq\n", 8),
    ("Features\t: fp asimd evtstrm aes\n", 2),
])
def test_without_a_description_the_processor_flags_tell(flags, doubles, monkeypatch,
                                                         tmp_path):
    """A compiler that prints no target description (clang): /proc/cpuinfo's flags."""
    monkeypatch.setattr(native, "_NATIVE_TARGETS", {})
    monkeypatch.setattr(native.subprocess, "run", _answer("", returncode=1))
    info = tmp_path / "cpuinfo"
    info.write_text("processor\t: 0\n" + flags)
    real_open = open

    def fake_open(path, *args, **kwargs):
        return real_open(info if path == "/proc/cpuinfo" else path, *args, **kwargs)

    monkeypatch.setattr("builtins.open", fake_open)
    assert native.native_doubles("clang") == doubles


def test_no_compiler_is_two_doubles():
    assert native.native_doubles(None) == 2


def test_this_machine_agrees_with_its_compiler():
    """The width here is what the compiler itself predefines for -march=native."""
    name = native.compiler()
    if name is None:
        pytest.skip("no C compiler")
    macros = subprocess.run([name, "-march=native", "-dM", "-E", "-x", "c", "/dev/null"],
                            capture_output=True, text=True, check=True).stdout
    expected = 8 if "__AVX512F__" in macros else 4 if "__AVX__" in macros else 2
    assert native.native_doubles(name) == expected


def test_the_compiler_follows_cc_and_path(monkeypatch, tmp_path):
    """The compiler is looked up once per $CC and $PATH, and again when either changes."""
    tool = tmp_path / "mycc"
    tool.write_text("#!/bin/sh\nexit 0\n")
    tool.chmod(0o755)
    monkeypatch.setenv("PATH", str(tmp_path))
    monkeypatch.setenv("CC", "mycc")
    assert native.compiler() == "mycc"
    monkeypatch.setenv("CC", "nonexistent-cc")
    assert native.compiler() is None  # neither it, cc nor gcc on this PATH
    monkeypatch.setenv("PATH", str(tmp_path / "nowhere"))
    monkeypatch.setenv("CC", "mycc")
    assert native.compiler() is None


def test_a_compiler_installed_later_is_found(monkeypatch, tmp_path):
    monkeypatch.setenv("PATH", str(tmp_path))
    monkeypatch.setenv("CC", "latecc")
    assert native.compiler() is None
    tool = tmp_path / "latecc"
    tool.write_text("#!/bin/sh\nexit 0\n")
    tool.chmod(0o755)
    assert native.compiler() == "latecc"
