"""ROBOTIS's dynamixel-sdk (Protocol 2.0) against the project's emulated XM540-W150: reads and
writes the registers the runtime uses, and checks the emulated servo turns under them.
Prints one JSON object; exit code 0 only if every check passed."""

import json
import sys
import time

from dynamixel_sdk import COMM_SUCCESS, PacketHandler, PortHandler

PORT, DXL_ID = sys.argv[1], int(sys.argv[2])
port = PortHandler(PORT)
ph = PacketHandler(2.0)
failures = []
out = {}


def check(what, res, err, want_err=0):
    if res != COMM_SUCCESS:
        failures.append(f"{what}: {ph.getTxRxResult(res)}")
    elif err != want_err:
        failures.append(f"{what}: status error {err} (expected {want_err})")


if not port.openPort() or not port.setBaudRate(1000000):
    print(json.dumps({"failures": [f"cannot open {PORT}"]}))
    sys.exit(1)
model, res, err = ph.ping(port, DXL_ID)
check("ping", res, err)
out["model"] = model
if model != 1120:
    failures.append(f"model {model}, expected 1120 (XM540-W150)")
check("torque off", *ph.write1ByteTxRx(port, DXL_ID, 64, 0))
check("operating mode 5", *ph.write1ByteTxRx(port, DXL_ID, 11, 5))
mode, res, err = ph.read1ByteTxRx(port, DXL_ID, 11)
check("read operating mode", res, err)
out["operating_mode"] = mode
check("current limit", *ph.write2ByteTxRx(port, DXL_ID, 38, 111))
check("goal current", *ph.write2ByteTxRx(port, DXL_ID, 102, 111))
check("profile velocity", *ph.write4ByteTxRx(port, DXL_ID, 112, 52))
pos0, res, err = ph.read4ByteTxRx(port, DXL_ID, 132)
check("read present position", res, err)
check("torque on", *ph.write1ByteTxRx(port, DXL_ID, 64, 1))
goal = (pos0 + 20 * 4096) & 0xFFFFFFFF
check("goal position", *ph.write4ByteTxRx(port, DXL_ID, 116, goal))
# EEPROM with the torque on: the servo answers with an access error (7).
check("operating mode with torque on", *ph.write1ByteTxRx(port, DXL_ID, 11, 1), want_err=7)
time.sleep(1.0)
pos1, res, err = ph.read4ByteTxRx(port, DXL_ID, 132)
check("read present position", res, err)
cur, res, err = ph.read2ByteTxRx(port, DXL_ID, 126)
check("read present current", res, err)
vel, res, err = ph.read4ByteTxRx(port, DXL_ID, 128)
check("read present velocity", res, err)
signed = lambda v, bits: v - (1 << bits) if v >= 1 << (bits - 1) else v
turned = signed(pos1, 32) - signed(pos0, 32)
out.update(turned_units=turned, present_current_units=signed(cur, 16), present_velocity_units=signed(vel, 32))
# 52 x 0.229 rev/min = 11.9 rev/min: about 0.2 turn (800 units) in a second of simulated time.
if not turned > 100:
    failures.append(f"the servo turned {turned} units in 1 s with the torque on")
if signed(vel, 32) <= 0:
    failures.append(f"present velocity {signed(vel, 32)}")
check("torque off", *ph.write1ByteTxRx(port, DXL_ID, 64, 0))
te, res, err = ph.read1ByteTxRx(port, DXL_ID, 64)
check("read torque enable", res, err)
if te != 0:
    failures.append("torque still on")
port.closePort()
out["failures"] = failures
print(json.dumps(out))
sys.exit(1 if failures else 0)
