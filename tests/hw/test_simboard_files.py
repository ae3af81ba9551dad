"""The simulated board's files follow no symlink (issue #10, item 10):
simboard_init opened ``STATE.tmp.<pid>`` with O_CREAT|O_TRUNC, so a symlink
planted there made a root `run` overwrite whatever it pointed at.  Now the
new state is made with mkostemp (O_EXCL, a random name) and renamed over the
path, a board is opened with O_NOFOLLOW, and the stand-in marker is made
with O_EXCL|O_NOFOLLOW."""

from __future__ import annotations

import os
import stat

import pytest
from conftest import CONFIGS

from furuta_rt import config
from furuta_rt.hw import comedi, s626, simboard

SECRET = b"root's 0600 file\n"


@pytest.fixture
def victim(tmp_path):
    v = tmp_path / "victim"
    v.write_bytes(SECRET)
    os.chmod(v, 0o600)
    return v


def test_a_symlink_at_the_old_temporary_name_is_not_followed(tmp_path, victim):
    state = tmp_path / "board"
    for pid in {os.getpid(), os.getppid()}:  # every name the old code could use
        os.symlink(victim, f"{state}.tmp.{pid}")
    simboard.SimBoard.create(state, amp_gain_a_per_v=1.0, kt_nm_per_a=1.0)
    assert victim.read_bytes() == SECRET
    st = os.lstat(state)
    assert stat.S_ISREG(st.st_mode) and stat.S_IMODE(st.st_mode) == 0o660
    assert simboard.SimBoard(state).state().ao_code[0] == 8191  # a working board


def test_a_symlink_at_the_state_path_is_replaced_not_written_through(tmp_path, victim):
    state = tmp_path / "board"
    os.symlink(victim, state)
    simboard.SimBoard.create(state, amp_gain_a_per_v=1.0, kt_nm_per_a=1.0)
    assert victim.read_bytes() == SECRET and not os.path.islink(state)


def test_a_board_behind_a_symlink_is_not_opened(tmp_path):
    real = tmp_path / "real"
    simboard.SimBoard.create(real, amp_gain_a_per_v=1.0, kt_nm_per_a=1.0)
    link = tmp_path / "link"
    os.symlink(real, link)
    with pytest.raises(simboard.SimboardError):
        simboard.SimBoard(link).state()
    os.environ["FURUTA_SIMBOARD_STATE"] = str(link)
    with pytest.raises(comedi.ComediError):
        comedi.Comedi("/dev/comedi0")


def test_the_stand_in_marker_is_not_written_through_a_symlink(victim):
    cfg = config.load_config(CONFIGS / "rig" / "s626-simulated.yaml", [])
    path = simboard.state_path_for(cfg.backend.s626.device)
    os.symlink(victim, path + ".stand-ins")
    s626.prepare_simulated(cfg, reset=True, stand_ins=True)
    assert victim.read_bytes() == SECRET
    marker = path + ".stand-ins"
    assert not os.path.islink(marker) and "stand-in" in open(marker).read()


def test_a_board_others_may_write_is_not_opened(tmp_path):
    state = tmp_path / "board"
    simboard.SimBoard.create(state, amp_gain_a_per_v=1.0, kt_nm_per_a=1.0)
    os.chmod(state, 0o666)  # anyone could truncate it under the RT thread's mapping
    with pytest.raises(simboard.SimboardError, match="Permission denied"):
        simboard.SimBoard(state).state()


@pytest.mark.root
def test_a_board_planted_by_another_user_is_not_opened(tmp_path):
    if os.geteuid() != 0:
        pytest.skip("needs root to make a file owned by someone else")
    state = tmp_path / "board"
    simboard.SimBoard.create(state, amp_gain_a_per_v=1.0, kt_nm_per_a=1.0)
    os.chown(state, 65534, 65534)
    with pytest.raises(simboard.SimboardError, match="Permission denied"):
        simboard.SimBoard(state).state()
