//! MAVLink message ids, command ids and constructors used by the agent and the simulator, in one
//! place so both build the same frames (field names are rust-mavlink's generated ones).

use mavlink::dialects::ardupilotmega::{
    self as mav, MavAutopilot, MavCmd, MavFrame, MavModeFlag, MavResult, MavSeverity, MavState,
    MavType, PositionTargetTypemask,
};
use nalgebra::Vector3;

use planner::geodesy::GeoPoint;

use crate::link::Msg;

pub const ID_SYS_STATUS: u32 = 1;
pub const ID_GPS_RAW_INT: u32 = 24;
pub const ID_ATTITUDE: u32 = 30;
pub const ID_LOCAL_POSITION_NED: u32 = 32;
pub const ID_GLOBAL_POSITION_INT: u32 = 33;
pub const ID_GPS_GLOBAL_ORIGIN: u32 = 49;
pub const ID_HOME_POSITION: u32 = 242;

pub const CMD_NAV_RETURN_TO_LAUNCH: u32 = 20;
pub const CMD_NAV_LAND: u32 = 21;
pub const CMD_NAV_TAKEOFF: u32 = 22;
pub const CMD_DO_SET_MODE: u32 = 176;
pub const CMD_COMPONENT_ARM_DISARM: u32 = 400;
pub const CMD_SET_MESSAGE_INTERVAL: u32 = 511;
pub const CMD_REQUEST_MESSAGE: u32 = 512;

/// SET_POSITION_TARGET_LOCAL_NED type mask: velocity + yaw (ignore position, acceleration,
/// force and yaw rate) = 0x09C7.
pub const TYPE_MASK_VELOCITY_YAW: u16 = 0x09C7;
/// MAV_FRAME_LOCAL_NED.
pub const FRAME_LOCAL_NED: u8 = 1;
/// MAV_TYPE_ONBOARD_CONTROLLER.
pub const MAV_TYPE_ONBOARD_CONTROLLER: u8 = 18;

/// MAV_CMD of a number, if the dialect knows it.
pub fn mav_cmd(id: u32) -> Option<MavCmd> {
    num_traits::FromPrimitive::from_u32(id)
}

/// A MAV_RESULT as its number.
pub fn result_code(r: MavResult) -> u8 {
    r as u8
}

fn mav_result(code: u8) -> MavResult {
    num_traits::FromPrimitive::from_u8(code).unwrap_or(MavResult::MAV_RESULT_FAILED)
}

/// The agent's HEARTBEAT: an onboard controller, not an autopilot.
pub fn heartbeat_onboard() -> Msg {
    Msg::HEARTBEAT(mav::HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: MavType::MAV_TYPE_ONBOARD_CONTROLLER,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        base_mode: MavModeFlag::empty(),
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    })
}

/// An autopilot's HEARTBEAT (the simulator's).
pub fn heartbeat_autopilot(autopilot: u8, base_mode: u8, custom_mode: u32, armed: bool) -> Msg {
    Msg::HEARTBEAT(mav::HEARTBEAT_DATA {
        custom_mode,
        mavtype: MavType::MAV_TYPE_QUADROTOR,
        autopilot: num_traits::FromPrimitive::from_u8(autopilot)
            .unwrap_or(MavAutopilot::MAV_AUTOPILOT_GENERIC),
        base_mode: MavModeFlag::from_bits_truncate(base_mode),
        system_status: if armed {
            MavState::MAV_STATE_ACTIVE
        } else {
            MavState::MAV_STATE_STANDBY
        },
        mavlink_version: 3,
    })
}

pub fn command_long(target: (u8, u8), command: MavCmd, p: [f32; 7], confirmation: u8) -> Msg {
    Msg::COMMAND_LONG(mav::COMMAND_LONG_DATA {
        param1: p[0],
        param2: p[1],
        param3: p[2],
        param4: p[3],
        param5: p[4],
        param6: p[5],
        param7: p[6],
        command,
        target_system: target.0,
        target_component: target.1,
        confirmation,
    })
}

/// COMMAND_ACK of `command` with MAV_RESULT `result`, addressed to `to` (system, component): the
/// sender of the command (MAVLink 2 extension fields; (0, 0) is everyone).
pub fn command_ack(command: MavCmd, result: u8, to: (u8, u8)) -> Msg {
    Msg::COMMAND_ACK(mav::COMMAND_ACK_DATA {
        command,
        result: mav_result(result),
        target_system: to.0,
        target_component: to.1,
        ..Default::default()
    })
}

/// STATUSTEXT with MAV_SEVERITY `severity` (3 error, 4 warning, 6 info); longer text is cut at
/// the field's 50 bytes.
pub fn statustext(severity: u8, text: &str) -> Msg {
    let mut buf = [0u8; 50];
    for (b, c) in buf.iter_mut().zip(text.bytes()) {
        *b = c;
    }
    Msg::STATUSTEXT(mav::STATUSTEXT_DATA {
        severity: num_traits::FromPrimitive::from_u8(severity)
            .unwrap_or(MavSeverity::MAV_SEVERITY_INFO),
        text: buf.into(),
        ..Default::default()
    })
}

/// A 16-byte MAVLink parameter id from `name` (cut at 16 bytes).
fn param_id(name: &str) -> [u8; 16] {
    let mut id = [0u8; 16];
    for (b, c) in id.iter_mut().zip(name.bytes()) {
        *b = c;
    }
    id
}

/// The name in a parameter id.
pub fn param_name(id: &[u8]) -> String {
    let end = id.iter().position(|b| *b == 0).unwrap_or(id.len());
    String::from_utf8_lossy(&id[..end]).into_owned()
}

/// PARAM_REQUEST_READ of the parameter `name`.
pub fn param_request_read(target: (u8, u8), name: &str) -> Msg {
    Msg::PARAM_REQUEST_READ(mav::PARAM_REQUEST_READ_DATA {
        param_index: -1,
        target_system: target.0,
        target_component: target.1,
        param_id: param_id(name).into(),
    })
}

/// PARAM_VALUE: the parameter `name` (index `index` of `count`) is `value` (REAL32).
pub fn param_value(name: &str, value: f32, index: u16, count: u16) -> Msg {
    Msg::PARAM_VALUE(mav::PARAM_VALUE_DATA {
        param_value: value,
        param_count: count,
        param_index: index,
        param_id: param_id(name).into(),
        param_type: mav::MavParamType::MAV_PARAM_TYPE_REAL32,
    })
}

/// The text of a STATUSTEXT.
pub fn statustext_str(s: &mav::STATUSTEXT_DATA) -> String {
    let bytes: &[u8] = s.text.as_ref();
    let end = bytes.iter().position(|b| *b == 0).unwrap_or(bytes.len());
    String::from_utf8_lossy(&bytes[..end]).into_owned()
}

/// NAMED_VALUE_FLOAT (name cut at 10 bytes) for the ground station.
pub fn named_value_float(time_boot_ms: u32, name: &str, value: f32) -> Msg {
    let mut buf = [0u8; 10];
    for (b, c) in buf.iter_mut().zip(name.bytes()) {
        *b = c;
    }
    Msg::NAMED_VALUE_FLOAT(mav::NAMED_VALUE_FLOAT_DATA {
        time_boot_ms,
        value,
        name: buf.into(),
    })
}

/// SET_POSITION_TARGET_LOCAL_NED: a LOCAL_NED velocity with absolute yaw (rad, 0 = north).
pub fn velocity_setpoint(
    target: (u8, u8),
    time_boot_ms: u32,
    vel_ned_mps: [f32; 3],
    yaw_rad: f32,
) -> Msg {
    Msg::SET_POSITION_TARGET_LOCAL_NED(mav::SET_POSITION_TARGET_LOCAL_NED_DATA {
        time_boot_ms,
        x: 0.0,
        y: 0.0,
        z: 0.0,
        vx: vel_ned_mps[0],
        vy: vel_ned_mps[1],
        vz: vel_ned_mps[2],
        afx: 0.0,
        afy: 0.0,
        afz: 0.0,
        yaw: yaw_rad,
        yaw_rate: 0.0,
        type_mask: PositionTargetTypemask::from_bits_truncate(TYPE_MASK_VELOCITY_YAW),
        target_system: target.0,
        target_component: target.1,
        coordinate_frame: MavFrame::MAV_FRAME_LOCAL_NED,
    })
}

/// Whether a COMMAND_ACK is for `me`: addressed to our system and component, or to nobody in
/// particular (target 0, as MAVLink 1 frames and older autopilots send it). On a link shared with
/// ground stations (a router, a vehicle with several outputs) the ACKs of their commands must
/// not pass for ours.
pub fn ack_is_for(ack: &mav::COMMAND_ACK_DATA, me: crate::link::Identity) -> bool {
    (ack.target_system == 0 || ack.target_system == me.system_id)
        && (ack.target_component == 0 || ack.target_component == me.component_id)
}

/// SET_GPS_GLOBAL_ORIGIN: MAVLink marks it superseded by MAV_CMD_DO_SET_GLOBAL_ORIGIN (2025-04),
/// but it is what ArduPilot and PX4 releases in the field act on.
#[allow(deprecated)]
pub fn set_gps_global_origin(target_system: u8, g: &GeoPoint) -> Msg {
    Msg::SET_GPS_GLOBAL_ORIGIN(mav::SET_GPS_GLOBAL_ORIGIN_DATA {
        latitude: (g.lat_deg * 1e7).round() as i32,
        longitude: (g.lon_deg * 1e7).round() as i32,
        altitude: (g.alt_m * 1e3).round() as i32,
        target_system,
        ..Default::default()
    })
}

pub fn gps_global_origin(g: &GeoPoint) -> Msg {
    Msg::GPS_GLOBAL_ORIGIN(mav::GPS_GLOBAL_ORIGIN_DATA {
        latitude: (g.lat_deg * 1e7).round() as i32,
        longitude: (g.lon_deg * 1e7).round() as i32,
        altitude: (g.alt_m * 1e3).round() as i32,
        ..Default::default()
    })
}

/// The geodetic point of a GPS_GLOBAL_ORIGIN.
pub fn origin_of(o: &mav::GPS_GLOBAL_ORIGIN_DATA) -> GeoPoint {
    GeoPoint {
        lat_deg: f64::from(o.latitude) * 1e-7,
        lon_deg: f64::from(o.longitude) * 1e-7,
        alt_m: f64::from(o.altitude) * 1e-3,
    }
}

pub fn local_position_ned(time_boot_ms: u32, p: Vector3<f64>, v: Vector3<f64>) -> Msg {
    Msg::LOCAL_POSITION_NED(mav::LOCAL_POSITION_NED_DATA {
        time_boot_ms,
        x: p.x as f32,
        y: p.y as f32,
        z: p.z as f32,
        vx: v.x as f32,
        vy: v.y as f32,
        vz: v.z as f32,
    })
}

pub fn attitude(time_boot_ms: u32, yaw_rad: f64) -> Msg {
    Msg::ATTITUDE(mav::ATTITUDE_DATA {
        time_boot_ms,
        yaw: yaw_rad as f32,
        ..Default::default()
    })
}

pub fn global_position_int(
    time_boot_ms: u32,
    g: &GeoPoint,
    relative_alt_m: f64,
    vel_ned_mps: Vector3<f64>,
    yaw_rad: f64,
) -> Msg {
    let hdg = (yaw_rad.to_degrees().rem_euclid(360.0) * 100.0) as u16;
    Msg::GLOBAL_POSITION_INT(mav::GLOBAL_POSITION_INT_DATA {
        time_boot_ms,
        lat: (g.lat_deg * 1e7).round() as i32,
        lon: (g.lon_deg * 1e7).round() as i32,
        alt: (g.alt_m * 1e3).round() as i32,
        relative_alt: (relative_alt_m * 1e3).round() as i32,
        vx: (vel_ned_mps.x * 100.0) as i16,
        vy: (vel_ned_mps.y * 100.0) as i16,
        vz: (vel_ned_mps.z * 100.0) as i16,
        hdg,
    })
}

pub fn home_position(g: &GeoPoint, home_ned_m: Vector3<f64>) -> Msg {
    Msg::HOME_POSITION(mav::HOME_POSITION_DATA {
        latitude: (g.lat_deg * 1e7).round() as i32,
        longitude: (g.lon_deg * 1e7).round() as i32,
        altitude: (g.alt_m * 1e3).round() as i32,
        x: home_ned_m.x as f32,
        y: home_ned_m.y as f32,
        z: home_ned_m.z as f32,
        q: [1.0, 0.0, 0.0, 0.0],
        ..Default::default()
    })
}

/// Whether SYS_STATUS says the pre-arm checks pass; `None` when it does not report them (PX4).
pub fn prearm_of(s: &mav::SYS_STATUS_DATA) -> Option<bool> {
    let bit = mav::MavSysStatusSensor::MAV_SYS_STATUS_PREARM_CHECK;
    (s.onboard_control_sensors_present.contains(bit)
        && s.onboard_control_sensors_enabled.contains(bit))
    .then(|| s.onboard_control_sensors_health.contains(bit))
}

/// GPS_RAW_INT with this fix type (0 no GPS, 1 no fix, 3 3-D) at `g`.
pub fn gps_raw_int(time_us: u64, fix_type: u8, g: &GeoPoint) -> Msg {
    use num_traits::FromPrimitive as _;
    Msg::GPS_RAW_INT(mav::GPS_RAW_INT_DATA {
        time_usec: time_us,
        lat: (g.lat_deg * 1e7).round() as i32,
        lon: (g.lon_deg * 1e7).round() as i32,
        alt: (g.alt_m * 1e3).round() as i32,
        eph: u16::MAX,
        epv: u16::MAX,
        vel: u16::MAX,
        cog: u16::MAX,
        fix_type: mav::GpsFixType::from_u8(fix_type).unwrap_or_default(),
        satellites_visible: if fix_type >= 3 { 12 } else { 0 },
        ..Default::default()
    })
}

pub const ID_AUTOPILOT_VERSION: u32 = 148;
/// MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES.
pub const CMD_REQUEST_AUTOPILOT_CAPABILITIES: u32 = 520;

/// AUTOPILOT_VERSION as the simulated vehicle reports itself: only what it implements (MAVLink 2,
/// COMMAND_INT, the mission protocol with MISSION_ITEM_INT, parameters as C-cast floats, local-NED
/// setpoints); `sw_version` packed as MAVLink wants (major.minor.patch.type in bytes).
pub fn autopilot_version(sw_version: u32, uid: u64) -> Msg {
    use mav::MavProtocolCapability as C;
    Msg::AUTOPILOT_VERSION(mav::AUTOPILOT_VERSION_DATA {
        capabilities: C::MAV_PROTOCOL_CAPABILITY_MAVLINK2
            | C::MAV_PROTOCOL_CAPABILITY_COMMAND_INT
            | C::MAV_PROTOCOL_CAPABILITY_MISSION_INT
            | C::MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT
            | C::MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
            | C::MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED,
        uid,
        flight_sw_version: sw_version,
        middleware_sw_version: 0,
        os_sw_version: 0,
        board_version: 0,
        vendor_id: 0,
        product_id: 0,
        flight_custom_version: [0; 8],
        middleware_custom_version: [0; 8],
        os_custom_version: [0; 8],
        ..Default::default()
    })
}

/// The answer to a PING request (`target_system == 0`) from `from`: the same time and sequence,
/// addressed back. (PING is deprecated in favour of TIMESYNC but ground software still sends it
/// and both autopilots answer it.)
#[allow(deprecated)]
pub fn ping_reply(req: &mav::PING_DATA, from_system: u8, from_component: u8) -> Msg {
    Msg::PING(mav::PING_DATA {
        time_usec: req.time_usec,
        seq: req.seq,
        target_system: from_system,
        target_component: from_component,
    })
}

/// The answer to a TIMESYNC request (`tc1 == 0`): our clock in `tc1`, the request's `ts1`.
pub fn timesync_reply(req: &mav::TIMESYNC_DATA, now_ns: i64) -> Msg {
    Msg::TIMESYNC(mav::TIMESYNC_DATA {
        tc1: now_ns,
        ts1: req.ts1,
        ..Default::default()
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::link::Identity;

    #[test]
    fn an_ack_addressed_to_another_station_is_not_ours() {
        let me = Identity {
            system_id: 1,
            component_id: 191,
        };
        let cmd = mav_cmd(CMD_DO_SET_MODE).expect("cmd");
        let ack = |to| match command_ack(cmd, 0, to) {
            Msg::COMMAND_ACK(a) => a,
            _ => unreachable!(),
        };
        assert!(ack_is_for(&ack((1, 191)), me));
        assert!(ack_is_for(&ack((0, 0)), me), "unaddressed (MAVLink 1)");
        assert!(ack_is_for(&ack((1, 0)), me));
        assert!(!ack_is_for(&ack((255, 190)), me), "the ground station's");
        assert!(!ack_is_for(&ack((1, 190)), me), "another component of ours");
    }
}
