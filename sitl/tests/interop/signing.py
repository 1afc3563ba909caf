#!/usr/bin/env python3
"""MAVLink 2 signing with pymavlink (`mav.setup_signing(key, sign_outgoing=True)`) against a
peer that holds a key (holdfast-sitl with `links.signing_key_file`, or holdfast with
`[security] require_signed = true`).

Flow: an observer with the key watches the target's HEARTBEAT (its frames must be signed and
verify). Without the key, with a wrong key, the target obeys nothing: the command gets no
COMMAND_ACK and, for the autopilot, the vehicle stays disarmed. With the key the command is
acknowledged (the autopilot arms). A captured signed frame, replayed on a fresh connection,
is obeyed by nothing.

Usage: signing.py --connect tcp:127.0.0.1:5760 --key HEX64 [--target 1/1] [--command arm|version]
Exit 0 and print PASS on success; exit 1 with the failed check otherwise.
"""
import argparse
import time

from mavpeer import ACCEPTED, M, Fail, check, connect, run

ARM = M.MAV_CMD_COMPONENT_ARM_DISARM
VERSION = M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES


def wait(m, types, cond, seconds):
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        msg = m.recv_match(type=types, blocking=True, timeout=0.5)
        if msg is not None and cond(msg):
            return msg
    return None


def command_msg(m, target, cmd, p1):
    return m.mav.command_long_encode(target[0], target[1], cmd, 0, p1, 0, 0, 0, 0, 0, 0)


def ack_for(m, cmd, seconds, comp=None):
    return wait(
        m,
        ["COMMAND_ACK"],
        lambda a: a.command == cmd and (comp is None or a.get_srcComponent() == comp),
        seconds,
    )


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--connect", required=True)
    ap.add_argument("--key", required=True, help="64 hex digits")
    ap.add_argument("--target", default="1/1", help="sysid/compid the commands go to")
    ap.add_argument("--command", default="arm", choices=["arm", "version"])
    a = ap.parse_args()
    key = bytes.fromhex(a.key)
    wrong = bytes([key[0] ^ 1]) + key[1:]
    target = tuple(int(x) for x in a.target.split("/"))
    cmd, p1 = (ARM, 1) if a.command == "arm" else (VERSION, 1)
    comp = target[1]
    # arm: the autopilot must accept; version: any answer of the target (holdfast says
    # UNSUPPORTED) shows it obeyed.
    answered = (lambda r: r == ACCEPTED) if a.command == "arm" else (lambda r: True)

    observer = connect(a.connect, key, sysid=254)
    hb = wait(
        observer,
        ["HEARTBEAT"],
        lambda h: h.get_srcSystem() == 1 and h.get_srcComponent() == comp,
        30,
    )
    check(hb is not None, "signed HEARTBEAT of %d/%d verified with the key" % target)
    check(observer.mav.signing.sig_count > 0, "the target signs what it sends")

    def armed():
        # The latest autopilot HEARTBEAT over 0.8 s (older ones are queued).
        last = None
        deadline = time.monotonic() + 0.8
        while time.monotonic() < deadline or last is None:
            h = wait(observer, ["HEARTBEAT"], lambda h: h.get_srcComponent() == 1, 5)
            if h is None:
                raise Fail("no autopilot HEARTBEAT")
            last = h
        return bool(last.base_mode & 128)

    # Without the key, with a wrong key: nothing obeyed.
    for what, k in [("unsigned", None), ("wrong key", wrong)]:
        m = connect(a.connect, k)
        for _ in range(3):
            m.mav.send(command_msg(m, target, cmd, p1))
            time.sleep(0.2)
        # An obeyed command is answered within milliseconds; 1.2 s of silence is a refusal.
        check(ack_for(m, cmd, 1.2, comp) is None, "%s: no COMMAND_ACK" % what)
        if a.command == "arm":
            check(not armed(), "%s: still disarmed" % what)
        m.close()

    # With the key: obeyed. Keep the signed bytes for the replay.
    good = connect(a.connect, key)
    captured = None
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        msg = command_msg(good, target, cmd, p1)
        buf = msg.pack(good.mav)
        good.write(buf)
        ack = ack_for(good, cmd, 2, comp)
        if ack is not None and answered(ack.result):
            captured = buf
            break
    check(captured is not None, "with the key: COMMAND_ACK from %d/%d" % target)
    check(captured[2] & 1 == 1, "the command was signed")
    if a.command == "arm":
        check(armed(), "with the key: armed")
        good.mav.send(command_msg(good, target, ARM, 0))
        check(ack_for(good, ARM, 5) is not None, "disarm with the key")
        deadline = time.monotonic() + 10
        while armed() and time.monotonic() < deadline:
            pass
        check(not armed(), "disarmed again")

    # Replay the captured signed frame on a fresh connection: refused.
    r = connect(a.connect, None, sysid=253)
    for _ in range(3):
        r.write(captured)
        time.sleep(0.2)
    if a.command == "arm":
        check(not armed(), "replayed signed arm: still disarmed")
    # The replay's ACK would go to the replaying link.
    check(ack_for(r, cmd, 1.2, comp) is None, "replayed signed frame: no COMMAND_ACK")
    print("PASS", flush=True)


if __name__ == "__main__":
    run(main)
