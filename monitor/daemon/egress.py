"""What the daemon may send to the vehicle: a fixed list, checked on every message sent.

The monitor observes; it never commands. Allowed: HEARTBEAT (as an onboard controller),
NAMED_VALUE_FLOAT and STATUSTEXT (its outputs), PARAM_REQUEST_READ (the frame parameters) and
COMMAND_LONG with MAV_CMD_SET_MESSAGE_INTERVAL or MAV_CMD_REQUEST_MESSAGE only (the rates of the
streams it reads). Anything else (an arming, mode, mission or parameter-setting message, any
other command) is refused by ``allowed`` and dropped by the daemon's sender, counted and logged:
a bug can never make the monitor change how the vehicle flies.
"""

from __future__ import annotations

from monitor.daemon.link import MAVLinkMessage, mavlink2

__all__ = ["ALLOWED_COMMANDS", "ALLOWED_MESSAGES", "allowed"]

ALLOWED_MESSAGES = frozenset(
    {
        mavlink2.MAVLINK_MSG_ID_HEARTBEAT,
        mavlink2.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT,
        mavlink2.MAVLINK_MSG_ID_STATUSTEXT,
        mavlink2.MAVLINK_MSG_ID_PARAM_REQUEST_READ,
        mavlink2.MAVLINK_MSG_ID_COMMAND_LONG,
    }
)
ALLOWED_COMMANDS = frozenset(
    {mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink2.MAV_CMD_REQUEST_MESSAGE}
)


def allowed(msg: MAVLinkMessage) -> bool:
    """True for a message the monitor may send (see the module docstring)."""
    msg_id = int(msg.get_msgId())
    if msg_id not in ALLOWED_MESSAGES:
        return False
    if msg_id == mavlink2.MAVLINK_MSG_ID_COMMAND_LONG:
        return bool(int(msg.command) in ALLOWED_COMMANDS)
    if msg_id == mavlink2.MAVLINK_MSG_ID_HEARTBEAT:
        return bool(int(msg.autopilot) == mavlink2.MAV_AUTOPILOT_INVALID)  # never as a vehicle
    return True
