"""The simulated Sensoray 626 board (csrc/simboard/) through ctypes: the s626
driver's behaviour (docs/sensoray626.md), comedilib's return conventions, the state
file shared between processes, the plant behind the DAC, and the faults.

The library: $FURUTA_SIMBOARD_LIB if set, else the built furuta_rt/_simboard*.so,
else compiled here with gcc into a session directory.  Plant tests use
virtual time (simboard_advance), so nothing waits except two short real-time
checks."""

from __future__ import annotations

import ctypes
import errno
import math
import os
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
from conftest import ROOT

from furuta_rt.hw import comedi
from furuta_rt.hw import simboard as sb

SOURCES = [
    *sorted(str(p.relative_to(ROOT)) for p in (ROOT / "csrc" / "simboard").glob("*.c")),
    "csrc/model.c",
    "csrc/plant.c",
]
CFLAGS = [
    "-std=c11",
    "-O2",
    "-Wall",
    "-Wextra",
    "-D_GNU_SOURCE",
    "-shared",
    "-fPIC",
    "-Icsrc",
    "-Icsrc/simboard",
]
DELTA = 2 * math.pi / 1000  # one count at the default 1000 counts/rev
GAIN, KT = 2.0, 0.05  # A/V, N*m/A: 1 V -> 0.1 N*m
PRE = 0x800000


def _gcc() -> str:
    cc = shutil.which("gcc") or shutil.which("cc")
    if not cc:
        pytest.skip("no C compiler to build the simulated board")
    return cc


@pytest.fixture(scope="session")
def sblib(tmp_path_factory) -> str:
    path = os.environ.get(sb.ENV_LIB)
    if not path:
        try:
            path = str(sb.library_path())
        except FileNotFoundError:
            out = tmp_path_factory.mktemp("simboard") / "simboard.so"
            subprocess.run(
                [_gcc(), *CFLAGS, *SOURCES, "-lm", "-lrt", "-o", str(out)], cwd=ROOT, check=True
            )
            path = str(out)
    mp = pytest.MonkeyPatch()
    mp.setenv(sb.ENV_LIB, path)  # for library_path() here and in child processes
    yield path
    mp.undo()


@pytest.fixture
def state(tmp_path, monkeypatch, sblib) -> str:
    path = str(tmp_path / "board")
    monkeypatch.setenv(sb.ENV_STATE, path)
    return path


def make(state: str, **kw) -> sb.SimBoard:
    kw.setdefault("amp_gain_a_per_v", GAIN)
    kw.setdefault("kt_nm_per_a", KT)
    kw.setdefault("virtual_time", True)
    return sb.SimBoard.create(state, **kw)


def run_child(code: str, timeout: float = 20.0) -> subprocess.CompletedProcess:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    return subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)],
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
        check=True,
    )


def spawn_child(code: str) -> subprocess.Popen:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    return subprocess.Popen(
        [sys.executable, "-c", textwrap.dedent(code)],
        env=env,
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )


def read_ao(c: comedi.Comedi) -> int:
    return c.data_read(1, 0)


# ---- the build and the ABI ----------------------------------------------------------
def test_compiles_warning_free(tmp_path):
    out = tmp_path / "simboard.so"
    subprocess.run(
        [_gcc(), *CFLAGS, "-Werror", *SOURCES, "-lm", "-lrt", "-o", str(out)], cwd=ROOT, check=True
    )
    lib = ctypes.CDLL(str(out))
    for name in (
        "comedi_open",
        "comedi_close",
        "comedi_lock",
        "comedi_unlock",
        "comedi_do_insnlist",
        "comedi_data_read",
        "comedi_data_write",
        "comedi_get_maxdata",
        "comedi_get_n_subdevices",
        "comedi_get_subdevice_type",
        "comedi_get_n_channels",
        "comedi_errno",
        "comedi_strerror",
        "simboard_init",
        "simboard_advance",
        "simboard_read_state",
        "simboard_inject",
    ):
        assert hasattr(lib, name), name


def test_insn_structs_have_the_comedi_layout():
    assert ctypes.sizeof(sb.ComediInsn) == 40
    assert sb.ComediInsn.data.offset == 8
    assert sb.ComediInsn.subdev.offset == 16
    assert sb.ComediInsn.chanspec.offset == 20
    assert ctypes.sizeof(sb.ComediInsnlist) == 16
    assert sb.ComediInsnlist.insns.offset == 8
    assert sb.cr_pack(3, 1, 2) == (2 << 24) | (1 << 16) | 3


def test_library_path_honours_env_and_says_how_to_build(monkeypatch, tmp_path, sblib):
    assert str(sb.library_path()) == sblib
    monkeypatch.setenv(sb.ENV_LIB, str(tmp_path / "nope.so"))
    with pytest.raises(FileNotFoundError, match="FURUTA_SIMBOARD_LIB"):
        sb.library_path()
    monkeypatch.delenv(sb.ENV_LIB)
    if not list(Path(sb.__file__).resolve().parent.parent.glob("_simboard*.so")):
        with pytest.raises(FileNotFoundError, match="pip install -e"):
            sb.library_path()


def test_state_path_from_device_name(monkeypatch, sblib):
    lib = sb.load()
    buf = ctypes.create_string_buffer(256)
    monkeypatch.delenv(sb.ENV_STATE, raising=False)
    assert lib.simboard_state_path(b"/dev/comedi0", buf, 256) == 0
    assert buf.value == b"/dev/shm/furuta-simboard-comedi0"
    assert sb.state_path_for("/dev/comedi1") == "/dev/shm/furuta-simboard-comedi1"
    monkeypatch.setenv(sb.ENV_STATE, "/tmp/x-board")
    assert lib.simboard_state_path(b"/dev/comedi0", buf, 256) == 0
    assert buf.value == b"/tmp/x-board"


# ---- the s626 layout ----------------------------------------------------------------
def test_subdevice_layout_and_maxdata(state):
    make(state)
    with comedi.Comedi() as c:
        assert c.n_subdevices() == 6
        assert [c.subdevice_type(s) for s in range(6)] == [
            sb.SUBD_AI,
            sb.SUBD_AO,
            sb.SUBD_DIO,
            sb.SUBD_DIO,
            sb.SUBD_DIO,
            sb.SUBD_COUNTER,
        ]
        assert [c.n_channels(s) for s in range(6)] == [16, 4, 16, 16, 16, 6]
        assert [c.maxdata(s) for s in range(6)] == [0x3FFF, 0x3FFF, 1, 1, 1, 0xFFFFFF]
        # comedilib's own errors for bad subdevices and channels
        assert c.maxdata(1, 4) == 0 and c.errno() == 0x1004  # BADCHAN
        assert c.subdevice_type(6) == -1 and c.errno() == 0x1003  # BADSUBD
        assert c.lib.comedi_strerror(0x1004) == b"Invalid channel"
        assert c.lib.comedi_strerror(errno.EACCES).decode() == os.strerror(errno.EACCES)
        assert c.data_read(0, 5) == 0x2000  # AI: 0 V


def test_open_of_a_missing_board_is_enodev(state):
    with pytest.raises(comedi.ComediError) as ei:
        comedi.Comedi()
    assert ei.value.errno == errno.ENODEV


# ---- DAC --------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "code, volts, out_code",
    [
        (0, -10.0, 0),
        (8191, 0.0, 8191),
        (16382, 10.0, 16382),
        (16383, 10.0, 16382),
        (4096, (4096 - 8191) * 10 / 8191, 4096),
        (8192, 10 / 8191, 8192),
    ],
)
def test_dac_code_to_volts(state, code, volts, out_code):
    b = make(state)
    with comedi.Comedi() as c:
        c.data_write(1, 0, code)
        assert read_ao(c) == code  # readback: what was written
    st = b.state()
    assert st.ao_code[0] == out_code
    assert st.volts == pytest.approx(volts, abs=1e-12)
    assert st.tau_nm == pytest.approx(volts * GAIN * KT, abs=1e-12)


def test_dac_readback_is_zero_before_the_first_write_although_at_0v(state):
    b = make(state)
    with comedi.Comedi() as c:
        assert read_ao(c) == 0
        assert [c.data_read(1, ch) for ch in range(4)] == [0, 0, 0, 0]
    st = b.state()
    assert st.ao_written == (False,) * 4
    assert st.ao_code == (8191,) * 4 and st.volts == 0.0 and st.tau_nm == 0.0


def test_dac_above_maxdata_is_einval_and_changes_nothing(state):
    b = make(state)
    with comedi.Comedi() as c:
        c.data_write(1, 0, 9000)
        with pytest.raises(comedi.ComediError) as ei:
            c.data_write(1, 0, 0x4000)
        assert ei.value.errno == errno.EINVAL
        assert read_ao(c) == 9000
    assert b.state().ao_code[0] == 9000


def test_torque_is_volts_gain_kt_saturated_at_tau_max(state):
    b = make(state, tau_max_nm=0.25)
    with comedi.Comedi() as c:
        c.data_write(1, 0, 8191 + 819)  # ~ +1 V -> 0.1 N*m
        st = b.state()
        assert st.tau_nm == pytest.approx(819 * 10 / 8191 * GAIN * KT)
        c.data_write(1, 0, 0)  # -10 V -> -1 N*m, clamped
        st = b.state()
        assert st.tau_cmd_nm == pytest.approx(-1.0) and st.tau_nm == -0.25
        c.data_write(1, 1, 16382)  # another channel: no torque
        assert b.state().tau_nm == -0.25


def test_ao_channel_is_configurable(state):
    b = make(state, ao_channel=2)
    with comedi.Comedi() as c:
        c.data_write(1, 0, 16382)
        assert b.state().tau_nm == 0.0
        c.data_write(1, 2, 16382)
        assert b.state().tau_nm == pytest.approx(10 * GAIN * KT)


# ---- counters ---------------------------------------------------------------------------
def test_counter_preload_quirk(state):
    make(state)
    with comedi.Comedi() as c:
        ret, _ = c.insnlist([(sb.INSN_CONFIG, 5, sb.cr_pack(0), [PRE])])
        assert ret == 1
        assert c.data_read(5, 0) == PRE
        ret, _ = c.insnlist([(sb.INSN_CONFIG, 5, sb.cr_pack(1), [PRE, 0])])
        assert ret == -1 and c.errno() == errno.EINVAL  # n must be 1
        ret, _ = c.insnlist([(sb.INSN_CONFIG, 5, sb.cr_pack(1), [])])
        assert ret == -1 and c.errno() == errno.EINVAL
        # the core reads data[0] as a config id: 31 (INSN_CONFIG_ARM) needs n = 2
        ret, _ = c.insnlist([(sb.INSN_CONFIG, 5, sb.cr_pack(1), [31])])
        assert ret == -1 and c.errno() == errno.EINVAL
        assert c.data_read(5, 1) == 0
        # INSN_WRITE loads the counter too; the preload register is 24 bits
        c.data_write(5, 2, 1234)
        assert c.data_read(5, 2) == 1234
        ret, _ = c.insnlist([(sb.INSN_CONFIG, 5, sb.cr_pack(3), [0x1ABCDEF])])
        assert ret == 1 and c.data_read(5, 3) == 0xABCDEF


def test_counters_count_relative_to_the_preload_and_wrap_at_24_bits(state):
    b = make(state, arm_sign=1, pend_sign=-1)
    with comedi.Comedi() as c:
        c.insnlist(
            [
                (sb.INSN_CONFIG, 5, sb.cr_pack(0), [0xFFFFFD]),
                (sb.INSN_CONFIG, 5, sb.cr_pack(1), [1]),
            ]
        )
        b.set_plant_state([5 * DELTA, 3 * DELTA, 0, 0])
        assert c.data_read(5, 0) == 2  # 0xfffffd + 5 wraps
        assert c.data_read(5, 1) == 0xFFFFFE  # 1 - 3 wraps
        st = b.state()
        assert st.counter[:2] == (2, 0xFFFFFE)
        assert st.signed_count(0, 0xFFFFFD) == 5 and st.signed_count(1, 1) == -3
        # preloading again: counts from where the joint is now
        c.insnlist([(sb.INSN_CONFIG, 5, sb.cr_pack(0), [PRE])])
        b.set_plant_state([2 * DELTA, 3 * DELTA, 0, 0])
        assert c.data_read(5, 0) == PRE - 3
        # channels no joint drives hold their value
        assert c.data_read(5, 4) == 0


def test_counter_read_and_dac_write_in_one_list(state):
    b = make(state, start="hanging")
    with comedi.Comedi() as c:
        ret, data = c.insnlist(
            [
                (sb.INSN_CONFIG, 5, sb.cr_pack(0), [PRE]),
                (sb.INSN_CONFIG, 5, sb.cr_pack(1), [PRE]),
            ]
        )
        assert ret == 2
        ret, data = c.insnlist(
            [
                (sb.INSN_READ, 5, sb.cr_pack(0), [0]),
                (sb.INSN_READ, 5, sb.cr_pack(1), [0]),
                (sb.INSN_WRITE, 1, sb.cr_pack(0), [9000]),
            ]
        )
        assert ret == 3 and data[0] == [PRE] and data[1] == [PRE]
    st = b.state()
    assert st.n_insnlists == 2 and st.ao_code[0] == 9000


# ---- instruction lists and comedilib's returns ------------------------------------------
def test_insnlist_error_runs_the_earlier_instructions_and_returns_minus_one(state):
    b = make(state)
    with comedi.Comedi() as c:
        ret, _ = c.insnlist(
            [
                (sb.INSN_WRITE, 1, sb.cr_pack(0), [10000]),
                (sb.INSN_CONFIG, 5, sb.cr_pack(0), [777]),
                (sb.INSN_WRITE, 1, sb.cr_pack(1), [0x4000]),  # above maxdata: EINVAL
                (sb.INSN_WRITE, 1, sb.cr_pack(0), [12000]),  # never runs
            ]
        )
        assert ret == -1 and c.errno() == errno.EINVAL
        assert read_ao(c) == 10000 and c.data_read(5, 0) == 777
        ret, _ = c.insnlist([(sb.INSN_READ, 9, 0, [0])])  # no such subdevice
        assert ret == -1 and c.errno() == errno.EINVAL
        ret, _ = c.insnlist([(sb.INSN_READ, 1, sb.cr_pack(4), [0])])  # bad channel
        assert ret == -1 and c.errno() == errno.EINVAL
        ret, _ = c.insnlist([(sb.INSN_READ, 1, sb.cr_pack(0, 1), [0])])  # bad range
        assert ret == -1 and c.errno() == errno.EINVAL
        ret, _ = c.insnlist([])
        assert ret == 0
    st = b.state()
    assert st.n_insnlists == 5 and st.n_failed == 4


def test_data_read_and_write_return_one(state):
    make(state)
    with comedi.Comedi() as c:
        v = ctypes.c_uint()
        assert c.lib.comedi_data_write(c.dev, 1, 0, 0, 0, 8191) == 1
        assert c.lib.comedi_data_read(c.dev, 1, 0, 0, 0, ctypes.byref(v)) == 1
        assert v.value == 8191
        assert c.lib.comedi_data_write(c.dev, 1, 7, 0, 0, 8191) == -1  # BADCHAN
        assert c.errno() == 0x1004


def test_gtod_and_dio(state):
    b = make(state)
    with comedi.Comedi() as c:
        ret, data = c.insnlist(
            [(sb.INSN_GTOD, 0, 0, [0, 0]), (sb.INSN_BITS, 2, 0, [0x00F0, 0x0050])]
        )
        assert ret == 2
        assert abs(data[0][0] + data[0][1] * 1e-6 - time.time()) < 5
        assert data[1] == [0x00F0, 0x0050]
        ret, data = c.insnlist([(sb.INSN_GTOD, 0, 0, [0])])
        assert ret == -1 and c.errno() == errno.EINVAL
        assert c.data_read(2, 4) == 1 and c.data_read(2, 5) == 0
    assert b.state().dio_state[0] == 0x0050


# ---- locks ---------------------------------------------------------------------------------
def test_lock_belongs_to_one_open(state):
    b = make(state)
    with comedi.Comedi() as a, comedi.Comedi() as other:
        a.lock(1)
        with pytest.raises(comedi.ComediError) as ei:
            a.lock(1)  # even the holder: EBUSY
        assert ei.value.errno == errno.EBUSY
        with pytest.raises(comedi.ComediError) as ei:
            other.data_write(1, 0, 9000)
        assert ei.value.errno == errno.EACCES
        with pytest.raises(comedi.ComediError) as ei:
            other.unlock(1)
        assert ei.value.errno == errno.EACCES
        other.data_read(5, 0)  # other subdevices are free
        a.data_write(1, 0, 9000)
        assert b.state().lock_pid[1] == os.getpid()
        a.unlock(1)
        other.lock(1)
    assert b.state().lock_pid == (0,) * 6  # released on close


def test_lock_from_another_process_and_release_when_it_dies(state):
    b = make(state)
    child = spawn_child("""
        import sys
        from furuta_rt.hw import comedi, simboard as sb
        c = comedi.Comedi()
        c.lock(1)
        c.lock(5)
        c.data_write(1, 0, 12000)
        print("locked", flush=True)
        sys.stdin.read()          # hold until killed
    """)
    try:
        assert child.stdout.readline().strip() == "locked"
        with comedi.Comedi() as c:
            assert b.state().lock_pid[1] == child.pid
            with pytest.raises(comedi.ComediError) as ei:
                c.lock(1)
            assert ei.value.errno == errno.EBUSY
            with pytest.raises(comedi.ComediError) as ei:
                c.data_write(1, 0, 8191)
            assert ei.value.errno == errno.EACCES
            ret, _ = c.insnlist([(sb.INSN_READ, 5, sb.cr_pack(0), [0])])
            assert ret == -1 and c.errno() == errno.EACCES
            child.send_signal(signal.SIGKILL)
            child.wait(10)
            c.lock(1)  # the holder is dead
            c.data_read(5, 0)
            st = b.state()
            assert st.lock_pid[1] == os.getpid() and st.lock_pid[5] == 0
            assert st.ao_code[0] == 12000  # its last output stays
    finally:
        if child.poll() is None:
            child.kill()
            child.wait(10)


# ---- the plant behind the DAC (virtual time) -----------------------------------------------
def test_positive_torque_turns_the_arm_positive(state):
    b = make(state, start="hanging", arm_sign=1)
    with comedi.Comedi() as c:
        c.data_write(1, 0, 8191 + 1638)  # +2 V -> 0.2 N*m
        b.advance(0.3)
        st = b.state()
        assert st.sim_time_s == pytest.approx(0.3)
        assert st.x[0] > 0.05 and st.x[2] > 0
        assert c.data_read(5, 0) == round(st.x[0] / DELTA)
    b2 = make(state, start="hanging", arm_sign=-1)
    with comedi.Comedi() as c:
        c.data_write(1, 0, 8191 + 1638)
        b2.advance(0.3)
        assert b2.state().signed_count(0, 0) < -5


def test_upright_pendulum_falls_with_the_dac_at_zero(state):
    b = make(state, x0=[0.0, 0.05, 0.0, 0.0])
    with comedi.Comedi() as c:
        c.data_write(1, 0, 8191)
        b.advance(1.0)
        st = b.state()
        assert abs(st.x[1]) > 1.0
        assert st.signed_count(1, 0) == round(st.x[1] / DELTA) - round(0.05 / DELTA)


def test_hanging_start_stays_at_rest(state):
    b = make(state, start="hanging", x0=[0.3, 0.0, 1.0, 1.0])
    b.advance(2.0)
    st = b.state()
    assert st.x[0] == pytest.approx(0.3, abs=1e-9)
    assert st.x[1] == pytest.approx(math.pi, abs=1e-9)
    assert max(abs(v) for v in st.x[2:]) < 1e-9
    assert st.counter == (0,) * 6 and st.tau_nm == 0.0


def test_virtual_time_does_not_move_without_advance(state):
    b = make(state, start="hanging")
    with comedi.Comedi() as c:
        c.data_write(1, 0, 16382)
        time.sleep(0.05)
        c.data_read(5, 0)
        assert b.state().sim_time_s == 0.0


def test_real_time_moves_the_plant_and_caps_a_catch_up(state):
    b = make(state, start="hanging", virtual_time=False)
    with comedi.Comedi() as c:
        c.data_write(1, 0, 8191 + 1638)
        t0 = b.state().sim_time_s
        time.sleep(0.15)
        st = b.state()
        assert 0.1 < st.sim_time_s - t0 < 2.0 and st.x[0] > 0
        assert st.n_time_skips == 0
    b = make(state, start="hanging", virtual_time=False, max_catchup_s=0.02)
    time.sleep(0.12)
    st = b.state()
    assert st.n_time_skips == 1
    assert st.sim_time_s == pytest.approx(0.02)
    assert st.skipped_s > 0.05


def test_the_board_outlives_the_process_that_wrote_the_dac(state):
    b = make(state)
    run_child("""
        from furuta_rt.hw import comedi, simboard as sb
        c = comedi.Comedi()
        c.data_write(1, 0, 12000)
        # exits without comedi_close: nothing zeroes the DAC
    """)
    st = b.state()
    assert st.ao_readback[0] == 12000 and st.ao_code[0] == 12000
    assert st.tau_nm == pytest.approx((12000 - 8191) * 10 / 8191 * GAIN * KT)
    with comedi.Comedi() as c:
        assert read_ao(c) == 12000


def test_reinit_detaches_the_old_board(state):
    make(state)
    with comedi.Comedi() as c:
        c.data_write(1, 0, 9000)
        make(state)
        with pytest.raises(comedi.ComediError) as ei:
            c.data_read(1, 0)
        assert ei.value.errno == errno.ENODEV
    with comedi.Comedi() as c:
        assert read_ao(c) == 0


# ---- faults --------------------------------------------------------------------------------
LIST3 = [
    (sb.INSN_WRITE, 1, sb.cr_pack(0), [9000]),
    (sb.INSN_WRITE, 1, sb.cr_pack(0), [9500]),
    (sb.INSN_READ, 5, sb.cr_pack(0), [0]),
]


def test_fault_instruction_fails_once(state):
    b = make(state)
    b.inject_insn_fail(1)
    with comedi.Comedi() as c:
        c.data_write(1, 0, 8191)  # a list of one: index 1 not reached
        ret, _ = c.insnlist(LIST3)
        assert ret == -1 and c.errno() == errno.EIO
        assert read_ao(c) == 9000  # instruction 0 ran, 1 did not
        ret, _ = c.insnlist(LIST3)
        assert ret == 3 and read_ao(c) == 9500
    assert b.state().fail_insn_index == -1


def test_fault_instruction_fails_in_every_list(state):
    b = make(state)
    b.inject_insn_fail(0, every_list=True, err=errno.ETIMEDOUT)
    with comedi.Comedi() as c:
        for _ in range(3):
            ret, _ = c.insnlist(LIST3)
            assert ret == -1 and c.errno() == errno.ETIMEDOUT
        with pytest.raises(comedi.ComediError):
            c.data_read(5, 0)
        b.clear_faults()
        assert c.insnlist(LIST3)[0] == 3
    assert b.state().n_failed == 4


def test_fault_stuck_counter_loses_counts(state):
    b = make(state)
    with comedi.Comedi() as c:
        b.set_plant_state([4 * DELTA, 0, 0, 0])
        assert c.data_read(5, 0) == 4
        b.inject_counter_stuck(0)
        b.set_plant_state([14 * DELTA, 2 * DELTA, 0, 0])
        assert c.data_read(5, 0) == 4  # stuck
        assert c.data_read(5, 1) == 2  # the other one counts
        assert b.state().stuck_mask == 1
        b.inject_counter_stuck(0, on=False)
        b.set_plant_state([19 * DELTA, 2 * DELTA, 0, 0])
        assert c.data_read(5, 0) == 9  # 10 counts lost


def test_fault_counter_glitch(state):
    b = make(state)
    with comedi.Comedi() as c:
        c.data_write(5, 1, PRE)
        b.inject_counter_glitch(1, 50)
        assert c.data_read(5, 1) == PRE + 50  # one read
        assert c.data_read(5, 1) == PRE
        b.inject_counter_glitch(1, -3, sticky=True)
        assert c.data_read(5, 1) == PRE - 3
        assert c.data_read(5, 1) == PRE - 3  # the counter kept them
        c.data_write(5, 0, 1)
        b.inject_counter_glitch(0, -2)
        assert c.data_read(5, 0) == 0xFFFFFF  # wraps too


def test_fault_vanish_from_another_process(state):
    b = make(state)
    with comedi.Comedi() as c:
        c.data_write(1, 0, 9000)
        run_child(f"""
            from furuta_rt.hw import comedi, simboard as sb
            sb.SimBoard({state!r}).inject_vanish()
        """)
        for call in (
            lambda: c.data_read(5, 0),
            lambda: c.data_write(1, 0, 8191),
            lambda: c.lock(1),
        ):
            with pytest.raises(comedi.ComediError) as ei:
                call()
            assert ei.value.errno == errno.ENODEV
        ret, _ = c.insnlist(LIST3)
        assert ret == -1 and c.errno() == errno.ENODEV
        assert c.n_subdevices() == 6  # comedilib's cached answers
        with pytest.raises(comedi.ComediError) as ei:
            comedi.Comedi()
        assert ei.value.errno == errno.ENODEV
        st = b.state()
        assert st.vanished and st.ao_code[0] == 9000  # the output stays where it was
        b.clear_faults()
        assert read_ao(c) == 9000


def test_bad_params_and_faults_are_refused(state):
    with pytest.raises(sb.SimboardError) as ei:
        sb.SimBoard.create_from_params(state, sb.default_params())  # gain, Kt unset
    assert ei.value.errno == errno.EINVAL
    with pytest.raises(sb.SimboardError):
        make(state, counts_per_rev=0)
    with pytest.raises(sb.SimboardError):
        make(state, arm_counter=1, pend_counter=1)
    b = make(state)
    with pytest.raises(sb.SimboardError):
        b.inject_counter_stuck(6)
    with pytest.raises(sb.SimboardError):
        b.advance(-1.0)
    with pytest.raises(sb.SimboardError) as ei:
        sb.SimBoard(state + ".missing").state()
    assert ei.value.errno == errno.ENOENT
