//! What the simulated vehicle streams and how often: the messages it can send, the default
//! streams each autopilot sends a ground station unasked, and the two ways to change them
//! (SET_MESSAGE_INTERVAL per message; ArduPilot's REQUEST_DATA_STREAM and `SRx_` rates per
//! stream group).
//!
//! - PX4: its "normal" MAVLink mode's rates (PX4 `mavlink_main.cpp`): ATTITUDE 15 Hz,
//!   GLOBAL_POSITION_INT 5, VFR_HUD 4, SYS_STATUS, EXTENDED_SYS_STATE, GPS_RAW_INT and
//!   LOCAL_POSITION_NED 1, HOME_POSITION and BATTERY_STATUS 0.5 Hz. PX4 ignores
//!   REQUEST_DATA_STREAM; so does this simulator in the PX4 flavour.
//! - ArduPilot: stream groups at the `SR0_*` parameters' rates (this simulator's defaults: see
//!   [`ARDUPILOT_GROUPS`]); the groups hold what ArduCopter puts in them (`GCS_Mavlink.cpp`):
//!   EXTENDED_STATUS SYS_STATUS, GPS_RAW_INT and MISSION_CURRENT; POSITION GLOBAL_POSITION_INT
//!   and LOCAL_POSITION_NED; EXTRA1 ATTITUDE; EXTRA2 VFR_HUD; EXTRA3 BATTERY_STATUS. ArduPilot
//!   sends EXTENDED_SYS_STATE outside these groups; here it rides with EXTENDED_STATUS.
//!
//! The message contents come from the vehicle ([`TelemetryView::message`]). The battery is a toy
//! (a 4S 10 Ah pack drawing 25 A armed, 0.5 A disarmed, voltage linear in the charge left): its
//! numbers only have to look like a battery to ground software.

use std::collections::BTreeMap;

use mavlink::dialects::ardupilotmega as mav;
use nalgebra::Vector3;

use planner::geodesy::{GeoPoint, LocalFrame};

use super::vehicle::{LandedState, VehicleSim};
use crate::flavour::Flavour;
use crate::link::Msg;
use crate::mavmsg;

pub const ID_VFR_HUD: u32 = 74;
pub const ID_BATTERY_STATUS: u32 = 147;
pub const ID_EXTENDED_SYS_STATE: u32 = 245;
pub const ID_MISSION_CURRENT: u32 = 42;

/// The messages the simulator can stream (some only once there is something to say: no
/// LOCAL_POSITION_NED before the vehicle is ready, no GPS_GLOBAL_ORIGIN without an origin).
pub const TELEMETRY_IDS: [u32; 11] = [
    mavmsg::ID_LOCAL_POSITION_NED,
    mavmsg::ID_ATTITUDE,
    mavmsg::ID_GLOBAL_POSITION_INT,
    mavmsg::ID_HOME_POSITION,
    mavmsg::ID_GPS_GLOBAL_ORIGIN,
    mavmsg::ID_SYS_STATUS,
    mavmsg::ID_GPS_RAW_INT,
    ID_VFR_HUD,
    ID_BATTERY_STATUS,
    ID_EXTENDED_SYS_STATE,
    ID_MISSION_CURRENT,
];

/// PX4's default streams: (message, Hz).
const PX4_DEFAULTS: [(u32, f64); 9] = [
    (mavmsg::ID_ATTITUDE, 15.0),
    (mavmsg::ID_GLOBAL_POSITION_INT, 5.0),
    (ID_VFR_HUD, 4.0),
    (mavmsg::ID_SYS_STATUS, 1.0),
    (ID_EXTENDED_SYS_STATE, 1.0),
    (mavmsg::ID_GPS_RAW_INT, 1.0),
    (mavmsg::ID_LOCAL_POSITION_NED, 1.0),
    (mavmsg::ID_HOME_POSITION, 0.5),
    (ID_BATTERY_STATUS, 0.5),
];

/// One ArduPilot stream group: its MAV_DATA_STREAM id, its `SR0_` parameter, this simulator's
/// default rate (Hz) and its messages.
#[derive(Debug)]
pub struct StreamGroup {
    pub stream_id: u8,
    pub param: &'static str,
    pub default_hz: f64,
    pub messages: &'static [u32],
}

/// ArduPilot's stream groups with messages this simulator has.
pub const ARDUPILOT_GROUPS: [StreamGroup; 5] = [
    StreamGroup {
        stream_id: 2,
        param: "SR0_EXT_STAT",
        default_hz: 2.0,
        messages: &[
            mavmsg::ID_SYS_STATUS,
            mavmsg::ID_GPS_RAW_INT,
            ID_MISSION_CURRENT,
            ID_EXTENDED_SYS_STATE,
        ],
    },
    StreamGroup {
        stream_id: 6,
        param: "SR0_POSITION",
        default_hz: 3.0,
        messages: &[
            mavmsg::ID_GLOBAL_POSITION_INT,
            mavmsg::ID_LOCAL_POSITION_NED,
        ],
    },
    StreamGroup {
        stream_id: 10,
        param: "SR0_EXTRA1",
        default_hz: 4.0,
        messages: &[mavmsg::ID_ATTITUDE],
    },
    StreamGroup {
        stream_id: 11,
        param: "SR0_EXTRA2",
        default_hz: 4.0,
        messages: &[ID_VFR_HUD],
    },
    StreamGroup {
        stream_id: 12,
        param: "SR0_EXTRA3",
        default_hz: 2.0,
        messages: &[ID_BATTERY_STATUS],
    },
];

/// MAV_DATA_STREAM_ALL.
const STREAM_ALL: u8 = 0;

/// The streams being sent: message id → (interval s, next send s). Ordered, so the same run
/// sends the same sequence.
#[derive(Debug, Clone, Default)]
pub struct Streams {
    rates: BTreeMap<u32, (f64, f64)>,
    /// The shortest interval allowed (the simulator's tick).
    min_interval_s: f64,
}

impl Streams {
    /// The flavour's default streams, starting at `now_s`.
    pub fn defaults(flavour: Flavour, min_interval_s: f64, now_s: f64) -> Self {
        let mut s = Streams {
            rates: BTreeMap::new(),
            min_interval_s,
        };
        match flavour {
            Flavour::Px4 => {
                for (id, hz) in PX4_DEFAULTS {
                    s.set_rate(id, hz, now_s);
                }
            }
            Flavour::Ardupilot => {
                for g in &ARDUPILOT_GROUPS {
                    s.set_group(g.stream_id, g.default_hz, now_s);
                }
            }
        }
        s
    }

    /// Sends `id` at `hz` (0 or less: stops it).
    pub fn set_rate(&mut self, id: u32, hz: f64, now_s: f64) {
        if hz > 0.0 && hz.is_finite() {
            let interval = (1.0 / hz).max(self.min_interval_s);
            self.rates.insert(id, (interval, now_s));
        } else {
            self.rates.remove(&id);
        }
    }

    /// SET_MESSAGE_INTERVAL: `us` µs between messages, 0 the default rate (here 1 Hz), −1 off.
    pub fn set_interval_us(&mut self, id: u32, us: f32, now_s: f64) {
        let hz = match us {
            u if u < 0.0 => 0.0,
            0.0 => 1.0,
            u => 1e6 / f64::from(u),
        };
        self.set_rate(id, hz, now_s);
    }

    /// An ArduPilot stream group (REQUEST_DATA_STREAM, an `SR0_` parameter) at `hz` (0: off);
    /// MAV_DATA_STREAM_ALL sets every group. Returns whether the group exists.
    pub fn set_group(&mut self, stream_id: u8, hz: f64, now_s: f64) -> bool {
        let mut any = false;
        for g in &ARDUPILOT_GROUPS {
            if stream_id == STREAM_ALL || g.stream_id == stream_id {
                any = true;
                for id in g.messages {
                    self.set_rate(*id, hz, now_s);
                }
            }
        }
        any
    }

    /// The messages due at `t_s`, each rescheduled one interval on (or from now, if late).
    pub fn due(&mut self, t_s: f64) -> Vec<u32> {
        let mut out = vec![];
        for (id, (interval, next)) in &mut self.rates {
            if *next <= t_s {
                out.push(*id);
                *next += *interval;
                if *next < t_s {
                    *next = t_s + *interval;
                }
            }
        }
        out
    }

    /// The rate of `id`, Hz (0 when not streamed).
    pub fn rate_hz(&self, id: u32) -> f64 {
        self.rates.get(&id).map_or(0.0, |(i, _)| 1.0 / i)
    }
}

/// The toy battery after `armed_s` seconds armed and `disarmed_s` disarmed: (voltage mV,
/// current cA, consumed mAh, remaining %).
fn battery(armed_s: f64, disarmed_s: f64) -> (u16, i16, i32, i8) {
    const CAPACITY_MAH: f64 = 10_000.0;
    let (armed_a, idle_a) = (25.0, 0.5);
    let used_mah = (armed_a * armed_s + idle_a * disarmed_s) / 3.6;
    let left = (1.0 - used_mah / CAPACITY_MAH).clamp(0.0, 1.0);
    let volts = 14.0 + 2.8 * left;
    (
        (volts * 1000.0) as u16,
        0,
        used_mah as i32,
        (left * 100.0).round() as i8,
    )
}

/// What the telemetry is made from.
#[derive(Debug)]
pub struct TelemetryView<'a> {
    pub v: &'a VehicleSim,
    /// The geodetic frame of LOCAL_NED (the EKF origin, or the fallback).
    pub origin: GeoPoint,
    pub time_boot_ms: u32,
    pub ready: bool,
    pub has_gps: bool,
    pub mission_seq: u16,
}

impl TelemetryView<'_> {
    /// The message `id` now, if the vehicle has it to say.
    pub fn message(&self, id: u32) -> Option<Msg> {
        let v = self.v;
        let (p, vel, ms) = (v.pos_ned_m(), v.vel_ned_mps(), self.time_boot_ms);
        let frame = LocalFrame::new(self.origin);
        let enu = |n: Vector3<f64>| crate::frame::vec_enu([n.x as f32, n.y as f32, n.z as f32]);
        match id {
            mavmsg::ID_LOCAL_POSITION_NED => {
                self.ready.then(|| mavmsg::local_position_ned(ms, p, vel))
            }
            mavmsg::ID_GPS_RAW_INT => {
                let fix = match (self.has_gps, self.ready) {
                    (false, _) => 0,
                    (true, false) => 1,
                    (true, true) => 3,
                };
                let g = frame.to_geodetic(&enu(p));
                Some(mavmsg::gps_raw_int(u64::from(ms) * 1000, fix, &g))
            }
            mavmsg::ID_ATTITUDE => Some(mavmsg::attitude(ms, v.yaw_rad())),
            mavmsg::ID_GLOBAL_POSITION_INT => {
                let e = enu(p);
                let home_alt = -v.home_ned_m().z;
                Some(mavmsg::global_position_int(
                    ms,
                    &frame.to_geodetic(&e),
                    e.z - home_alt,
                    vel,
                    v.yaw_rad(),
                ))
            }
            mavmsg::ID_HOME_POSITION => {
                let h = v.home_ned_m();
                Some(mavmsg::home_position(&frame.to_geodetic(&enu(h)), h))
            }
            mavmsg::ID_GPS_GLOBAL_ORIGIN => v.origin().map(|o| mavmsg::gps_global_origin(&o)),
            mavmsg::ID_SYS_STATUS => Some(self.sys_status()),
            ID_VFR_HUD => {
                let e = enu(p);
                let speed = Vector3::new(vel.x, vel.y, 0.0).norm() as f32;
                let airborne = v.armed() && !v.landed();
                Some(Msg::VFR_HUD(mav::VFR_HUD_DATA {
                    airspeed: speed,
                    groundspeed: speed,
                    alt: (self.origin.alt_m + e.z) as f32,
                    climb: -vel.z as f32,
                    heading: v.yaw_rad().to_degrees().rem_euclid(360.0) as i16,
                    throttle: if airborne { 50 } else { 0 },
                }))
            }
            ID_BATTERY_STATUS => {
                let (mv, ca, used, pct) = battery(v.armed_s(), v.time_s() - v.armed_s());
                let mut voltages = [u16::MAX; 10];
                voltages[0] = mv;
                Some(Msg::BATTERY_STATUS(mav::BATTERY_STATUS_DATA {
                    current_consumed: used,
                    energy_consumed: -1,
                    temperature: i16::MAX,
                    voltages,
                    current_battery: ca,
                    battery_remaining: pct,
                    battery_function: mav::MavBatteryFunction::MAV_BATTERY_FUNCTION_ALL,
                    mavtype: mav::MavBatteryType::MAV_BATTERY_TYPE_LIPO,
                    ..Default::default()
                }))
            }
            ID_EXTENDED_SYS_STATE => {
                use mav::MavLandedState as L;
                let landed_state = match v.landed_state() {
                    LandedState::OnGround => L::MAV_LANDED_STATE_ON_GROUND,
                    LandedState::InAir => L::MAV_LANDED_STATE_IN_AIR,
                    LandedState::Takeoff => L::MAV_LANDED_STATE_TAKEOFF,
                    LandedState::Landing => L::MAV_LANDED_STATE_LANDING,
                };
                Some(Msg::EXTENDED_SYS_STATE(mav::EXTENDED_SYS_STATE_DATA {
                    vtol_state: mav::MavVtolState::MAV_VTOL_STATE_UNDEFINED,
                    landed_state,
                }))
            }
            ID_MISSION_CURRENT => Some(Msg::MISSION_CURRENT(mav::MISSION_CURRENT_DATA {
                seq: self.mission_seq,
                ..Default::default()
            })),
            _ => None,
        }
    }

    /// SYS_STATUS as ArduPilot reports it: gyro, accelerometer, compass, barometer, AHRS and
    /// (when fitted) GPS present and enabled, healthy once the vehicle is ready, and the pre-arm
    /// check bit; the toy battery.
    fn sys_status(&self) -> Msg {
        use mav::MavSysStatusSensor as S;
        let mut present = S::MAV_SYS_STATUS_SENSOR_3D_GYRO
            | S::MAV_SYS_STATUS_SENSOR_3D_ACCEL
            | S::MAV_SYS_STATUS_SENSOR_3D_MAG
            | S::MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
            | S::MAV_SYS_STATUS_AHRS
            | S::MAV_SYS_STATUS_PREARM_CHECK;
        if self.has_gps {
            present |= S::MAV_SYS_STATUS_SENSOR_GPS;
        }
        let waiting =
            S::MAV_SYS_STATUS_AHRS | S::MAV_SYS_STATUS_SENSOR_GPS | S::MAV_SYS_STATUS_PREARM_CHECK;
        let health = if self.ready {
            present
        } else {
            present & !waiting
        };
        let v = self.v;
        let (mv, ca, _, pct) = battery(v.armed_s(), v.time_s() - v.armed_s());
        Msg::SYS_STATUS(mav::SYS_STATUS_DATA {
            onboard_control_sensors_present: present,
            onboard_control_sensors_enabled: present,
            onboard_control_sensors_health: health,
            voltage_battery: mv,
            current_battery: ca,
            battery_remaining: pct,
            ..Default::default()
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn px4_streams_its_defaults_and_ardupilot_its_groups() {
        let px4 = Streams::defaults(Flavour::Px4, 0.02, 0.0);
        assert_eq!(px4.rate_hz(mavmsg::ID_ATTITUDE), 15.0);
        assert_eq!(px4.rate_hz(ID_BATTERY_STATUS), 0.5);
        let mut ap = Streams::defaults(Flavour::Ardupilot, 0.02, 0.0);
        assert_eq!(ap.rate_hz(mavmsg::ID_LOCAL_POSITION_NED), 3.0);
        assert_eq!(ap.rate_hz(mavmsg::ID_HOME_POSITION), 0.0);
        // REQUEST_DATA_STREAM POSITION at 10 Hz, then everything off.
        assert!(ap.set_group(6, 10.0, 0.0));
        assert_eq!(ap.rate_hz(mavmsg::ID_GLOBAL_POSITION_INT), 10.0);
        assert!(!ap.set_group(1, 10.0, 0.0), "RAW_SENSORS has nothing here");
        ap.set_group(STREAM_ALL, 0.0, 0.0);
        assert!(ap.due(100.0).is_empty());
    }

    #[test]
    fn due_messages_come_at_their_rate() {
        let mut s = Streams::default();
        s.set_interval_us(mavmsg::ID_ATTITUDE, 100_000.0, 0.0);
        s.set_interval_us(mavmsg::ID_SYS_STATUS, 0.0, 0.0);
        let mut counts = (0, 0);
        for k in 0..=100 {
            for id in s.due(f64::from(k) * 0.01 + 1e-9) {
                if id == mavmsg::ID_ATTITUDE {
                    counts.0 += 1;
                } else {
                    counts.1 += 1;
                }
            }
        }
        assert_eq!(counts, (11, 2));
        s.set_interval_us(mavmsg::ID_ATTITUDE, -1.0, 0.0);
        assert_eq!(s.rate_hz(mavmsg::ID_ATTITUDE), 0.0);
    }

    #[test]
    fn the_battery_drains_while_armed() {
        let (full_mv, _, _, full) = battery(0.0, 0.0);
        let (mv, _, used, pct) = battery(600.0, 60.0);
        assert_eq!(full, 100);
        assert!(
            mv < full_mv && pct < 100 && used > 4000,
            "{mv} {pct} {used}"
        );
    }
}
