//! Autopilot flavours: what ArduPilot Copter and PX4 call their modes, and how each is asked to
//! change mode. Shared by the agent and the simulated autopilot so both speak the same numbers
//! (checked against ArduPilot's and PX4's sources; see `../shared/reference/mavlink-facts.md`).

use std::fmt;

use crate::named::Named;

/// MAV_AUTOPILOT_ARDUPILOTMEGA.
pub const MAV_AUTOPILOT_ARDUPILOT: u8 = 3;
/// MAV_AUTOPILOT_PX4.
pub const MAV_AUTOPILOT_PX4: u8 = 12;
/// MAV_MODE_FLAG_SAFETY_ARMED in HEARTBEAT.base_mode.
pub const BASE_MODE_ARMED: u8 = 128;
/// MAV_MODE_FLAG_CUSTOM_MODE_ENABLED in HEARTBEAT.base_mode and DO_SET_MODE's param1.
pub const BASE_MODE_CUSTOM: u8 = 1;

/// Which autopilot is on the other end.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Flavour {
    /// ArduPilot Copter: GUIDED mode, velocity held for GUID_TIMEOUT (3 s).
    Ardupilot,
    /// PX4 multicopter: OFFBOARD mode, needs a setpoint stream above 2 Hz (COM_OF_LOSS_T 1 s).
    Px4,
}

/// The modes the agent cares about; everything else is `Other(custom_mode)`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// The mode the agent commands in: ArduPilot GUIDED, PX4 OFFBOARD.
    Guided,
    /// Return to launch: ArduPilot RTL, PX4 AUTO.RTL.
    Rtl,
    /// ArduPilot LAND, PX4 AUTO.LAND.
    Land,
    /// Hold position: ArduPilot LOITER (5), PX4 AUTO.LOITER (PX4's offboard-loss action).
    Loiter,
    /// A pilot-flown mode: ArduPilot STABILIZE (0), PX4 POSCTL.
    Manual,
    /// Flying the uploaded mission: ArduPilot AUTO (3), PX4 AUTO.MISSION.
    Auto,
    Other(u32),
}

impl serde::Serialize for Mode {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(&self.to_string())
    }
}

impl fmt::Display for Mode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Mode::Other(m) => write!(f, "custom mode {m}"),
            m => write!(f, "{m:?}"),
        }
    }
}

const fn px4(main: u32, sub: u32) -> u32 {
    (main << 16) | (sub << 24)
}

const PX4_OFFBOARD: u32 = px4(6, 0);
const PX4_POSCTL: u32 = px4(3, 0);
const PX4_AUTO_LOITER: u32 = px4(4, 3);
const PX4_AUTO_RTL: u32 = px4(4, 5);
const PX4_AUTO_LAND: u32 = px4(4, 6);
const PX4_AUTO_MISSION: u32 = px4(4, 4);
/// PX4 AUTO.TAKEOFF (ArduPilot has no takeoff mode: it takes off in GUIDED or AUTO).
pub const PX4_AUTO_TAKEOFF: u32 = px4(4, 2);

impl Flavour {
    /// The parameters that limit the autopilot's horizontal speed and acceleration when it is
    /// flown by velocity setpoints, with the factor that turns each into m/s and m/s²:
    /// ArduPilot WPNAV_SPEED (cm/s) and WPNAV_ACCEL (cm/s²), PX4 MPC_XY_VEL_MAX and MPC_ACC_HOR.
    pub fn limit_params(self) -> [(&'static str, f64); 2] {
        match self {
            Flavour::Ardupilot => [("WPNAV_SPEED", 0.01), ("WPNAV_ACCEL", 0.01)],
            Flavour::Px4 => [("MPC_XY_VEL_MAX", 1.0), ("MPC_ACC_HOR", 1.0)],
        }
    }

    /// The flavour of a HEARTBEAT's `autopilot` field, if it is one we fly with.
    pub fn from_mav_autopilot(autopilot: u8) -> Option<Flavour> {
        match autopilot {
            MAV_AUTOPILOT_ARDUPILOT => Some(Flavour::Ardupilot),
            MAV_AUTOPILOT_PX4 => Some(Flavour::Px4),
            _ => None,
        }
    }

    pub fn mav_autopilot(self) -> u8 {
        match self {
            Flavour::Ardupilot => MAV_AUTOPILOT_ARDUPILOT,
            Flavour::Px4 => MAV_AUTOPILOT_PX4,
        }
    }

    /// HEARTBEAT.custom_mode of `mode`.
    pub fn custom_mode(self, mode: Mode) -> u32 {
        match (self, mode) {
            (_, Mode::Other(m)) => m,
            (Flavour::Ardupilot, Mode::Guided) => 4,
            (Flavour::Ardupilot, Mode::Rtl) => 6,
            (Flavour::Ardupilot, Mode::Land) => 9,
            (Flavour::Ardupilot, Mode::Loiter) => 5,
            (Flavour::Ardupilot, Mode::Manual) => 0,
            (Flavour::Ardupilot, Mode::Auto) => 3,
            (Flavour::Px4, Mode::Guided) => PX4_OFFBOARD,
            (Flavour::Px4, Mode::Rtl) => PX4_AUTO_RTL,
            (Flavour::Px4, Mode::Land) => PX4_AUTO_LAND,
            (Flavour::Px4, Mode::Loiter) => PX4_AUTO_LOITER,
            (Flavour::Px4, Mode::Manual) => PX4_POSCTL,
            (Flavour::Px4, Mode::Auto) => PX4_AUTO_MISSION,
        }
    }

    /// The mode a HEARTBEAT.custom_mode means.
    pub fn decode_mode(self, custom_mode: u32) -> Mode {
        [
            Mode::Guided,
            Mode::Rtl,
            Mode::Land,
            Mode::Loiter,
            Mode::Manual,
            Mode::Auto,
        ]
        .into_iter()
        .find(|m| self.custom_mode(*m) == custom_mode)
        .unwrap_or(Mode::Other(custom_mode))
    }

    /// MAV_CMD_DO_SET_MODE's (param1, param2, param3) for `mode`: ArduPilot takes the custom mode
    /// in param2; PX4 the main mode in param2 and the sub mode in param3.
    pub fn set_mode_params(self, mode: Mode) -> [f32; 3] {
        let c = self.custom_mode(mode);
        match self {
            Flavour::Ardupilot => [f32::from(BASE_MODE_CUSTOM), c as f32, 0.0],
            Flavour::Px4 => [
                f32::from(BASE_MODE_CUSTOM),
                ((c >> 16) & 0xff) as f32,
                ((c >> 24) & 0xff) as f32,
            ],
        }
    }

    /// The custom mode DO_SET_MODE's params ask for (the inverse of [`Flavour::set_mode_params`]),
    /// or `None` if they are not a custom-mode request.
    pub fn custom_mode_from_params(self, p1: f32, p2: f32, p3: f32) -> Option<u32> {
        let as_u8 = |x: f32| (x.is_finite() && (0.0..=255.0).contains(&x)).then_some(x as u32);
        if as_u8(p1)? & u32::from(BASE_MODE_CUSTOM) == 0 {
            return None;
        }
        match self {
            Flavour::Ardupilot => (p2.is_finite() && p2 >= 0.0).then_some(p2 as u32),
            Flavour::Px4 => Some(px4(as_u8(p2)?, as_u8(p3)?)),
        }
    }

    /// The name the autopilot gives its commanding mode.
    pub fn guided_name(self) -> &'static str {
        match self {
            Flavour::Ardupilot => "GUIDED",
            Flavour::Px4 => "OFFBOARD",
        }
    }
}

impl Named for Flavour {
    const WHAT: &'static str = "autopilot";
    const ALL: &'static [Flavour] = &[Flavour::Ardupilot, Flavour::Px4];
    fn name(self) -> &'static str {
        match self {
            Flavour::Ardupilot => "ardupilot",
            Flavour::Px4 => "px4",
        }
    }
    fn help(self) -> &'static str {
        match self {
            Flavour::Ardupilot => {
                "ArduPilot Copter: GUIDED mode, velocity held for GUID_TIMEOUT (3 s)"
            }
            Flavour::Px4 => {
                "PX4 multicopter: OFFBOARD mode, needs a setpoint stream above 2 Hz (COM_OF_LOSS_T 1 s)"
            }
        }
    }
}

impl fmt::Display for Flavour {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Flavour::Ardupilot => "ArduPilot",
            Flavour::Px4 => "PX4",
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mode_numbers_match_the_autopilots() {
        assert_eq!(Flavour::Ardupilot.custom_mode(Mode::Guided), 4);
        assert_eq!(Flavour::Px4.custom_mode(Mode::Guided), 393_216);
        assert_eq!(Flavour::Px4.custom_mode(Mode::Rtl), 84_148_224);
        assert_eq!(Flavour::Px4.custom_mode(Mode::Land), 100_925_440);
        assert_eq!(Flavour::Px4.custom_mode(Mode::Loiter), 50_593_792);
        assert_eq!(Flavour::Px4.set_mode_params(Mode::Guided), [1.0, 6.0, 0.0]);
        assert_eq!(Flavour::Px4.set_mode_params(Mode::Land), [1.0, 4.0, 6.0]);
        assert_eq!(
            Flavour::Ardupilot.set_mode_params(Mode::Land),
            [1.0, 9.0, 0.0]
        );
    }

    #[test]
    fn set_mode_params_round_trip() {
        for f in [Flavour::Ardupilot, Flavour::Px4] {
            for m in [
                Mode::Guided,
                Mode::Rtl,
                Mode::Land,
                Mode::Loiter,
                Mode::Manual,
            ] {
                let [a, b, c] = f.set_mode_params(m);
                let custom = f.custom_mode_from_params(a, b, c).expect("custom");
                assert_eq!(f.decode_mode(custom), m, "{f} {m}");
            }
            assert_eq!(f.custom_mode_from_params(0.0, 4.0, 0.0), None);
            assert_eq!(f.custom_mode_from_params(f32::NAN, 4.0, 0.0), None);
        }
        assert_eq!(Flavour::Ardupilot.decode_mode(17), Mode::Other(17));
    }
}
