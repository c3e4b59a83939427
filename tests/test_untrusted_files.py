"""Files from outside are bounded before they are read (issue 21, items 1-5).

`moto-cosim simulate` and every reader of SSP files and FMUs take files from
anywhere: a device, a FIFO, a huge file, a zip bomb, an archive whose sources
point outside it, two members of one name, a folder where an FMU is expected.
Each is refused with one line naming the file, before it is read or extracted.
"""

import os
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

import pytest

from moto_cosim import cli
from moto_cosim.cosim import master, ssp
from moto_cosim.cosim import system as cosim_system
from moto_cosim.files import untrusted
from moto_cosim.errors import MotoCosimError, SystemDefinitionError, UntrustedFileError

SCENARIO = "ch3-state-feedback-set1"


@pytest.fixture(scope="module")
def package(fmus, tmp_path_factory):
    """An exported .ssp of a short scenario (0.05 s)."""
    path = tmp_path_factory.mktemp("pkg") / ("%s.ssp" % SCENARIO)
    assert cli.main(["export", SCENARIO, "--out", str(path), "--stop", "0.05"]) == 0
    return path


def _members(path):
    with zipfile.ZipFile(path) as zf:
        return {i.filename: zf.read(i) for i in zf.infolist()}


def _write_zip(path, members, compression=zipfile.ZIP_DEFLATED):
    with zipfile.ZipFile(path, "w", compression=compression) as zf:
        for name, data in members:
            zf.writestr(name, data)
    return path


def _simulate(argv, capsys):
    code = cli.main(["simulate"] + [str(a) for a in argv])
    err = capsys.readouterr().err
    return code, err


def _extractions():
    return {p.name for p in Path(tempfile.gettempdir()).glob("moto_cosim_ssp_%d_*" % os.getpid())}


# ---------------------------------------------------------------- 1: not a regular file, size
def test_simulate_refuses_a_device_before_reading_it(capsys, tmp_path):
    code, err = _simulate(["/dev/zero", "--out", tmp_path / "o"], capsys)
    assert code == 2
    assert err.strip() == ("moto-cosim simulate: error: system file /dev/zero is a character "
                           "device, not a regular file")


def test_simulate_refuses_a_fifo_without_blocking(tmp_path):
    fifo = tmp_path / "pipe.ssp"
    os.mkfifo(fifo)
    proc = subprocess.run([sys.executable, "-m", "moto_cosim.cli", "simulate", str(fifo),
                           "--out", str(tmp_path / "o")], capture_output=True, text=True,
                          timeout=60)  # today: blocks forever opening the FIFO
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.strip() == ("moto-cosim simulate: error: system file %s is a FIFO "
                                   "(named pipe), not a regular file" % fifo)


def test_read_system_refuses_a_device():
    with pytest.raises(SystemDefinitionError, match="/dev/zero is a character device"):
        ssp.read_system("/dev/zero")


def test_an_ssd_above_the_size_limit_is_refused_before_it_is_parsed(package, tmp_path,
                                                                   monkeypatch, capsys):
    folder = tmp_path / "loop"
    with zipfile.ZipFile(package) as zf:
        zf.extractall(folder)
    ssd = folder / "SystemStructure.ssd"
    size = ssd.stat().st_size
    monkeypatch.setattr(untrusted, "MAX_XML_SIZE", size - 1)
    with pytest.raises(SystemDefinitionError) as info:
        ssp.read_system(ssd)
    assert str(info.value) == ("system file %s is %s (%d bytes), above the limit of %s for a "
                               "system file (moto_cosim.untrusted)"
                               % (ssd, untrusted._size_text(size), size,
                                  untrusted._size_text(size - 1)))
    code, err = _simulate([folder, "--out", tmp_path / "o"], capsys)  # the folder form too
    assert code == 2 and "above the limit" in err and "SystemStructure.ssd" in err
    monkeypatch.setattr(untrusted, "MAX_XML_SIZE", size)
    assert ssp.read_system(ssd).name  # at the limit it is read


# ------------------------------------------------------- 2: declared sizes, ratio, total
def test_a_zip_bomb_member_is_refused_before_extraction(package, tmp_path, capsys):
    bomb = tmp_path / "bomb.ssp"
    members = list(_members(package).items())
    _write_zip(bomb, members + [("resources/zeros.bin", b"\0" * (16 << 20))])
    with zipfile.ZipFile(bomb) as zf:
        info = zf.getinfo("resources/zeros.bin")
        ratio = info.file_size // info.compress_size
    assert ratio > untrusted.MAX_RATIO
    before = _extractions()
    code, err = _simulate([bomb, "--out", tmp_path / "o"], capsys)
    assert code == 2
    assert err.strip() == (
        "moto-cosim simulate: error: SSP archive %s: member 'resources/zeros.bin' would "
        "inflate %d times (16 MiB from %s), above the limit ratio of %d (a zip bomb?)"
        % (bomb.resolve(), ratio, untrusted._size_text(info.compress_size), untrusted.MAX_RATIO))
    assert _extractions() == before  # nothing extracted, no folder left
    assert not (tmp_path / "o").exists()


def test_declared_member_size_and_total_are_capped(package, tmp_path, monkeypatch):
    big = tmp_path / "big.ssp"
    members = list(_members(package).items())
    _write_zip(big, members + [("resources/a.bin", os.urandom(3 << 20)),
                               ("resources/b.bin", os.urandom(3 << 20))])
    monkeypatch.setattr(untrusted, "MAX_MEMBER_SIZE", 2 << 20)
    with pytest.raises(SystemDefinitionError, match=r"member 'resources/a.bin' declares 3 MiB "
                       r"uncompressed, above the limit of 2 MiB"):
        ssp.read_system(big)
    monkeypatch.setattr(untrusted, "MAX_MEMBER_SIZE", 4 << 20)
    monkeypatch.setattr(untrusted, "MAX_TOTAL_SIZE", 5 << 20)
    with pytest.raises(SystemDefinitionError, match=r"its members declare 6\.\d+ MiB "
                       r"uncompressed in all, above the limit of 5 MiB"):
        ssp.read_system(big)


def test_an_fmu_with_a_zip_bomb_member_is_refused(fmus, tmp_path):
    fmu = tmp_path / "Plant.fmu"
    members = list(_members(fmus["MotorcyclePlant"]).items())
    _write_zip(fmu, members + [("resources/zeros.bin", b"\0" * (16 << 20))])
    system = cosim_system.System("bomb")
    system.add_component("plant", fmu)
    with pytest.raises(SystemDefinitionError, match=r"component 'plant': FMU file %s: member "
                       r"'resources/zeros.bin' would inflate \d+ times" % fmu):
        master.simulate(system, stop_time=0.01, step=0.01)


# ------------------------------------------------------- 3: sources inside the package
def _with_source(package, out, source):
    members = _members(package)
    text = members["SystemStructure.ssd"].decode()
    old = 'source="resources/MotorcyclePlant.fmu"'
    assert old in text
    members["SystemStructure.ssd"] = text.replace(old, 'source="%s"' % source).encode()
    return _write_zip(out, members.items())


@pytest.mark.parametrize("form", ["relative", "absolute", "uri"])
def test_a_source_outside_the_archive_is_refused(fmus, package, tmp_path, capsys, form):
    target = fmus["MotorcyclePlant"].resolve()
    source = {"relative": "../" * 12 + str(target).lstrip("/"),
              "absolute": str(target),
              "uri": target.as_uri()}[form]
    bad = _with_source(package, tmp_path / "outside.ssp", source)
    code, err = _simulate([bad, "--out", tmp_path / "o"], capsys)
    assert code == 2
    assert ("component 'plant': source %r resolves outside the archive (a source in an .ssp "
            "must name one of its members)" % source) in err, err
    assert not (tmp_path / "o").exists()


def test_an_ssd_may_name_fmus_anywhere(fmus, package, tmp_path):
    # documented: an .ssd (or a folder) is the user's own description; its sources are
    # resolved against its folder and may be elsewhere (run writes ../../build/fmu/...)
    folder = tmp_path / "loop"
    with zipfile.ZipFile(package) as zf:
        zf.extractall(folder)
    ssd = folder / "SystemStructure.ssd"
    rel = os.path.relpath(fmus["MotorcyclePlant"].resolve(), folder)
    ssd.write_text(ssd.read_text().replace('source="resources/MotorcyclePlant.fmu"',
                                           'source="%s"' % rel))
    system = ssp.read_system(ssd)
    assert system.components["plant"].source == fmus["MotorcyclePlant"].resolve()


# ------------------------------------------------------- 4: duplicate members
def test_two_members_of_one_name_are_refused(package, tmp_path, capsys):
    members = _members(package)
    dup = tmp_path / "dup.ssp"
    with pytest.warns(UserWarning, match="Duplicate name"):
        _write_zip(dup, list(members.items()) + [("SystemStructure.ssd", b"<broken/>")])
    code, err = _simulate([dup, "--out", tmp_path / "o"], capsys)
    assert code == 2
    assert err.strip() == ("moto-cosim simulate: error: SSP archive %s holds the member "
                           "'SystemStructure.ssd' twice (which one is meant is ambiguous)"
                           % dup.resolve())


# ------------------------------------------------------- 5: a folder as an FMU
def test_an_fmu_path_that_is_a_folder_is_named_as_such(tmp_path):
    folder = tmp_path / "Plant.fmu"
    folder.mkdir()
    system = cosim_system.System("folder")
    system.add_component("plant", folder)
    with pytest.raises(SystemDefinitionError) as info:
        master.simulate(system, stop_time=0.01, step=0.01)
    assert str(info.value) == ("component 'plant': FMU file %s is a folder, not a regular file "
                               "(an FMU is a zip archive; a folder of an extracted FMU is not "
                               "read)" % folder)


def test_the_checks_are_motocosim_errors(tmp_path):
    with pytest.raises(UntrustedFileError) as info:
        untrusted.check_regular_file(tmp_path, 10, "file")
    assert isinstance(info.value, MotoCosimError) and isinstance(info.value, ValueError)


# ------------------------------------------------------- the other readers
def test_the_libcosim_step_reader_is_bounded_too(package, tmp_path, monkeypatch):
    """ssp.osp_step (libcosim's macro step, read before the system) checks the archive."""
    assert ssp.osp_step(package) is not None
    assert ssp.osp_step("/dev/zero") is None  # not opened (before: read without bound)
    bomb = tmp_path / "bomb.ssp"
    members = _members(package)
    with pytest.warns(UserWarning, match="Duplicate name"):
        _write_zip(bomb, list(members.items()) + [("SystemStructure.ssd", b"<x/>")])
    assert ssp.osp_step(bomb) is None  # refused, not the last member read
    monkeypatch.setattr(untrusted, "MAX_XML_SIZE", 100)
    assert ssp.osp_step(package) is None  # its SystemStructure.ssd declares more


def test_libcosim_names_what_is_not_a_regular_file():
    from moto_cosim.interop import libcosim
    from moto_cosim.errors import LibcosimError

    with pytest.raises(LibcosimError, match="SSP system /dev/zero is not a regular file"):
        libcosim._ssd_path("/dev/zero")


def _open_descriptors():
    return len(os.listdir("/proc/self/fd"))


@pytest.mark.parametrize("opener", ["check_zip", "plain ZipFile"])
def test_a_ctrl_c_inside_the_zip_constructor_leaves_nothing_behind(package, monkeypatch, opener):
    """A KeyboardInterrupt between ZipFile's open() and the rest of its set-up.

    ``zipfile.ZipFile.__init__`` opens the file, sets ``_fileRefCnt`` and only then
    ``_writing``; interrupted in between, the plain class's ``__del__`` raises
    AttributeError ("Exception ignored in ...", seen once in 200 Ctrl-Cs of the soak
    test) and leaks the descriptor. The archive checker's class closes it cleanly.
    The plain class is the control: the same interruption shows the fault there.
    """
    import gc
    import threading
    import types

    def interrupted():
        raise KeyboardInterrupt

    unraisable = []
    monkeypatch.setattr(sys, "unraisablehook", unraisable.append)
    monkeypatch.setattr(zipfile, "threading", types.SimpleNamespace(RLock=interrupted))
    before = _open_descriptors()
    with pytest.raises(KeyboardInterrupt):
        if opener == "check_zip":
            untrusted.check_zip(package, "SSP archive")
        else:
            zipfile.ZipFile(package)
    gc.collect()
    monkeypatch.setattr(zipfile, "threading", threading)
    if opener == "check_zip":
        assert unraisable == [] and _open_descriptors() == before
    else:
        assert [type(u.exc_value) for u in unraisable] == [AttributeError]
        assert "_writing" in str(unraisable[0].exc_value)


@pytest.mark.parametrize("opener", ["check_zip", "plain ZipFile"])
def test_a_ctrl_c_while_a_closed_zip_is_freed_is_not_lost(package, monkeypatch, opener):
    """A KeyboardInterrupt raised as a closed archive object is freed.

    ``zipfile.ZipFile.__del__`` is Python code: a SIGINT that lands in it is
    printed as "Exception ignored in ZipFile.__del__" and swallowed, so the
    Ctrl-C does not stop the caller (seen once in the soak test's 200 Ctrl-Cs,
    CI of 2026-12-21). A trace function that raises KeyboardInterrupt on entry
    to any Python ``__del__`` of zipfile stands in for the signal. The archive
    checker's object runs no Python code when it is freed, so nothing is
    swallowed; the plain class is the control.
    """
    import gc

    def tracer(frame, event, arg):
        if event == "call" and frame.f_code.co_name == "__del__" \
                and frame.f_code.co_filename == zipfile.__file__:
            raise KeyboardInterrupt
        return None

    unraisable = []
    monkeypatch.setattr(sys, "unraisablehook", unraisable.append)
    zf = untrusted.check_zip(package, "SSP archive") if opener == "check_zip" \
        else zipfile.ZipFile(package)
    assert zf.namelist()  # a real, open archive
    zf.close()
    before = _open_descriptors()
    old = sys.gettrace()
    sys.settrace(tracer)
    try:
        del zf
        gc.collect()
    finally:
        sys.settrace(old)
    assert _open_descriptors() == before
    if opener == "check_zip":
        assert unraisable == []
    else:
        assert [type(u.exc_value) for u in unraisable] == [KeyboardInterrupt]
