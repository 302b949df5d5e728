"""`hara serve` and `hara record` refuse what they cannot use in one line, exit status 2."""

from __future__ import annotations

from test_capture_cli import free_ports

from hara_testing import run_cli


def test_record_without_an_answer_names_the_address_and_the_fix(capsys, tmp_path):
    command, data = free_ports(2)
    code, _, err = run_cli(capsys, "record", "--natnet", "127.0.0.1", "--command-port", command, "--data-port", data,
                           "--connect-timeout", 0.5, "--out", tmp_path / "x.h5")
    assert code == 2 and err.count("\n") == 1 + err.count("NatNet client")  # one line of error
    assert f"127.0.0.1:{command}: no answer from Motive within 0.5 s" in err and "--local 127.0.0.1" in err
    assert not (tmp_path / "x.h5").exists()


def test_record_refuses_an_existing_file_and_a_bad_pupil_address(capsys, tmp_path):
    existing = tmp_path / "old.h5"
    existing.write_bytes(b"keep me")
    code, _, err = run_cli(capsys, "record", "--natnet", "127.0.0.1", "--out", existing)
    assert code == 2 and "already exists; pass --force" in err and existing.read_bytes() == b"keep me"
    code, _, err = run_cli(capsys, "record", "--natnet", "127.0.0.1", "--pupil", "127.0.0.1:http",
                           "--out", tmp_path / "y.h5")
    assert code == 2 and "--pupil is HOST or HOST:PORT. Got '127.0.0.1:http' instead." in err


def test_serve_needs_one_source_and_a_session_with_frames(capsys, tmp_path):
    code, _, err = run_cli(capsys, "serve", "natnet", "--duration", 0)
    assert code == 2 and "Say what to stream: --from SESSION.h5 or --simulate" in err
    code, _, err = run_cli(capsys, "serve", "natnet", "--from", tmp_path / "missing.h5", "--duration", 0)
    assert code == 2 and "missing.h5: no such file" in err
    code, _, err = run_cli(capsys, "serve", "natnet", "--simulate", "--natnet-version", "four", "--duration", 0)
    assert code == 2 and "A NatNet version is MAJOR.MINOR" in err


def test_lsl_outlets_need_a_session_file(capsys):
    code, _, err = run_cli(capsys, "serve", "natnet", "--simulate", "--lsl", "--duration", 0, "--command-port", 0,
                           "--data-port", 0)
    assert code == 2 and "--lsl streams a session file" in err
