//! AUTO: the simulated vehicle flying its uploaded mission, free of I/O. Stepped every tick
//! while the vehicle is in AUTO (ArduPilot AUTO, PX4 AUTO.MISSION) and armed; it gives the
//! vehicle one target at a time ([`VehicleSim::goto`], [`VehicleSim::climb_to`],
//! [`VehicleSim::land`]) and reports MISSION_CURRENT / MISSION_ITEM_REACHED events.
//!
//! Commands flown: NAV_TAKEOFF (climb where it is), NAV_WAYPOINT (fly there at V_max; reached
//! within param2 m, at least [`ACCEPT_RADIUS_M`]; then hold param1 s), NAV_LOITER_TIME (hold
//! param1 s), NAV_LOITER_UNLIM (hold), NAV_LAND (fly there if it has a position, descend,
//! disarm), NAV_RETURN_TO_LAUNCH (the RTL mode). Anything else is skipped with a STATUSTEXT.
//! Frames: global (absolute or relative altitude) and LOCAL_NED. On ArduPilot item 0 is home and
//! the mission starts at 1; on the ground ArduPilot waits for MAV_CMD_MISSION_START, PX4 starts
//! when armed. After the last item the vehicle holds where it is (ArduPilot Copter's default).

use mavlink::dialects::ardupilotmega::{MavCmd, MavFrame};
use nalgebra::Vector3;

use planner::geodesy::{GeoPoint, LocalFrame};

use super::mission::Item;
use super::vehicle::{LandedState, VehicleSim};
use crate::flavour::{Flavour, Mode};

/// Least waypoint acceptance radius, m.
pub const ACCEPT_RADIUS_M: f64 = 2.0;
/// A takeoff is complete within this many metres of its altitude.
const TAKEOFF_DONE_M: f64 = 0.5;

/// What the runner tells the ground station.
#[derive(Debug, Clone, PartialEq)]
pub enum AutoEvent {
    /// MISSION_CURRENT: the item now flown.
    Current(u16),
    /// MISSION_ITEM_REACHED.
    Reached(u16),
    Text(String),
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Phase {
    /// Not flying an item (not in AUTO, or waiting for MISSION_START).
    Idle,
    /// The current item's target was given.
    Going,
    /// Reached; holding until the time (infinite: for ever).
    Holding { until_s: f64 },
    /// The mission ended.
    Done,
}

/// The mission runner.
#[derive(Debug, Clone)]
pub struct AutoRunner {
    flavour: Flavour,
    current: u16,
    phase: Phase,
    /// ArduPilot on the ground: MISSION_START was received.
    started: bool,
    version: u64,
}

impl AutoRunner {
    pub fn new(flavour: Flavour) -> Self {
        AutoRunner {
            flavour,
            current: first_item(flavour),
            phase: Phase::Idle,
            started: false,
            version: 0,
        }
    }

    /// The item flown (or next to fly).
    pub fn current(&self) -> u16 {
        self.current
    }

    /// MISSION_SET_CURRENT / MAV_CMD_MISSION_START's first item.
    pub fn set_current(&mut self, seq: u16) -> Vec<AutoEvent> {
        self.current = seq.max(first_item(self.flavour));
        self.phase = Phase::Idle;
        vec![AutoEvent::Current(self.current)]
    }

    /// MAV_CMD_MISSION_START.
    pub fn start(&mut self) {
        self.started = true;
        if self.phase == Phase::Done {
            self.current = first_item(self.flavour);
            self.phase = Phase::Idle;
        }
    }

    /// One tick at `t_s` with the mission `items` (stored as version `version`) and the EKF
    /// origin `origin`.
    pub fn step(
        &mut self,
        v: &mut VehicleSim,
        items: &[Item],
        version: u64,
        origin: GeoPoint,
        t_s: f64,
    ) -> Vec<AutoEvent> {
        let mut out = vec![];
        if version != self.version {
            self.version = version;
            self.current = first_item(self.flavour);
            self.phase = Phase::Idle;
        }
        // A landing item ends with the touchdown, which disarms.
        let touched_down = self.phase == Phase::Going
            && !v.armed()
            && v.landed()
            && items
                .get(usize::from(self.current))
                .is_some_and(|i| i.command == MavCmd::MAV_CMD_NAV_LAND);
        if touched_down {
            self.phase = Phase::Done;
            out.push(AutoEvent::Reached(self.current));
            out.push(AutoEvent::Text("Mission complete".into()));
        }
        if v.mode() != Mode::Auto || !v.armed() {
            if self.phase != Phase::Done {
                self.phase = Phase::Idle;
            }
            if !v.armed() {
                self.started = false;
            }
            return out;
        }
        let waiting = self.flavour == Flavour::Ardupilot && v.landed() && !self.started;
        if self.phase == Phase::Idle && !waiting {
            if let Some(e) = self.begin(v, items, origin) {
                out.push(e);
            }
            out.push(AutoEvent::Current(self.current));
        }
        if self.phase == Phase::Going
            && let Some(item) = items.get(usize::from(self.current))
            && self.reached(v, item, origin)
        {
            out.push(AutoEvent::Reached(self.current));
            let hold = match item.command {
                MavCmd::MAV_CMD_NAV_WAYPOINT | MavCmd::MAV_CMD_NAV_LOITER_TIME => {
                    f64::from(item.param1.max(0.0))
                }
                MavCmd::MAV_CMD_NAV_LOITER_UNLIM => f64::INFINITY,
                _ => 0.0,
            };
            self.phase = Phase::Holding {
                until_s: t_s + hold,
            };
        }
        if let Phase::Holding { until_s } = self.phase
            && t_s >= until_s
        {
            let last = usize::from(self.current) + 1 >= items.len();
            let ends = items.get(usize::from(self.current)).is_some_and(|i| {
                matches!(
                    i.command,
                    MavCmd::MAV_CMD_NAV_LAND | MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH
                )
            });
            if last || ends {
                self.phase = Phase::Done;
                out.push(AutoEvent::Text("Mission complete".into()));
            } else {
                self.current += 1;
                self.phase = Phase::Idle;
            }
        }
        out
    }

    /// Gives the vehicle the current item's target.
    fn begin(&mut self, v: &mut VehicleSim, items: &[Item], origin: GeoPoint) -> Option<AutoEvent> {
        let Some(item) = items.get(usize::from(self.current)) else {
            self.phase = Phase::Done;
            v.goto(v.pos_ned_m(), 0.0);
            return None;
        };
        self.phase = Phase::Going;
        let speed = f64::INFINITY;
        match item.command {
            MavCmd::MAV_CMD_NAV_TAKEOFF => {
                let up = -(target_ned(item, v, origin).z - v.home_ned_m().z);
                v.climb_to(up.max(TAKEOFF_DONE_M * 2.0));
            }
            MavCmd::MAV_CMD_NAV_WAYPOINT
            | MavCmd::MAV_CMD_NAV_LOITER_TIME
            | MavCmd::MAV_CMD_NAV_LOITER_UNLIM => {
                v.goto(target_ned(item, v, origin), speed);
            }
            MavCmd::MAV_CMD_NAV_LAND => {
                let mut p = target_ned(item, v, origin);
                p.z = v.pos_ned_m().z;
                v.goto(p, speed);
            }
            MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH => v.force_mode(Mode::Rtl),
            other => {
                self.phase = Phase::Holding {
                    until_s: f64::NEG_INFINITY,
                };
                return Some(AutoEvent::Text(format!(
                    "Mission: skipped {other:?} (not simulated)"
                )));
            }
        }
        None
    }

    /// Whether the current item's target is reached (a landing: touched down and disarmed is
    /// handled by the vehicle; here the horizontal arrival starts the descent).
    fn reached(&mut self, v: &mut VehicleSim, item: &Item, origin: GeoPoint) -> bool {
        let p = v.pos_ned_m();
        match item.command {
            MavCmd::MAV_CMD_NAV_TAKEOFF => p.z - target_ned(item, v, origin).z <= TAKEOFF_DONE_M,
            MavCmd::MAV_CMD_NAV_LAND => {
                let t = target_ned(item, v, origin);
                let horiz = Vector3::new(t.x - p.x, t.y - p.y, 0.0).norm();
                let landing = v.landed_state() == LandedState::Landing;
                if horiz <= ACCEPT_RADIUS_M && !landing && !v.landed() {
                    v.land();
                }
                v.landed()
            }
            MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH => true,
            _ => {
                let radius = f64::from(item.param2).max(ACCEPT_RADIUS_M);
                (target_ned(item, v, origin) - p).norm() <= radius
            }
        }
    }
}

/// The first item flown: ArduPilot's item 0 is home.
fn first_item(flavour: Flavour) -> u16 {
    match flavour {
        Flavour::Ardupilot => 1,
        Flavour::Px4 => 0,
    }
}

/// An item's position in LOCAL_NED (a global item without a position — lat and lon 0 — is
/// where the vehicle is, at the item's altitude).
pub fn target_ned(item: &Item, v: &VehicleSim, origin: GeoPoint) -> Vector3<f64> {
    use MavFrame as F;
    let here = v.pos_ned_m();
    let home_up = -v.home_ned_m().z;
    let z = f64::from(item.z);
    #[allow(deprecated)]
    match item.frame {
        F::MAV_FRAME_LOCAL_NED => {
            Vector3::new(f64::from(item.x) * 1e-4, f64::from(item.y) * 1e-4, z)
        }
        F::MAV_FRAME_GLOBAL
        | F::MAV_FRAME_GLOBAL_INT
        | F::MAV_FRAME_GLOBAL_RELATIVE_ALT
        | F::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT => {
            let relative = matches!(
                item.frame,
                F::MAV_FRAME_GLOBAL_RELATIVE_ALT | F::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
            );
            let up = if relative {
                home_up + z
            } else {
                z - origin.alt_m
            };
            if item.x == 0 && item.y == 0 {
                return Vector3::new(here.x, here.y, -up);
            }
            let enu = LocalFrame::new(origin).to_enu(&GeoPoint {
                lat_deg: f64::from(item.x) * 1e-7,
                lon_deg: f64::from(item.y) * 1e-7,
                alt_m: origin.alt_m,
            });
            Vector3::new(enu.y, enu.x, -up)
        }
        _ => here,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::vehicle::VehicleConfig;
    use planner::kinematics::KinematicLimits;

    const ORIGIN: GeoPoint = GeoPoint {
        lat_deg: -35.36,
        lon_deg: 149.16,
        alt_m: 584.0,
    };

    fn item(seq: u16, command: MavCmd, p1: f32, north_m: f64, alt_m: f32) -> Item {
        let g = LocalFrame::new(ORIGIN).to_geodetic(&Vector3::new(0.0, north_m, 0.0));
        Item {
            seq,
            command,
            param1: p1,
            frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
            x: (g.lat_deg * 1e7).round() as i32,
            y: (g.lon_deg * 1e7).round() as i32,
            z: alt_m,
            ..Default::default()
        }
    }

    #[test]
    fn ardupilot_flies_takeoff_waypoint_hold_and_land_after_mission_start() {
        let limits = KinematicLimits {
            v_max_mps: 20.0,
            a_max_mps2: 10.0,
        };
        let mut v = VehicleSim::new(VehicleConfig::new(Flavour::Ardupilot, limits, Some(ORIGIN)));
        let items = vec![
            item(0, MavCmd::MAV_CMD_NAV_WAYPOINT, 0.0, 0.0, 0.0),
            item(1, MavCmd::MAV_CMD_NAV_TAKEOFF, 0.0, 0.0, 20.0),
            item(2, MavCmd::MAV_CMD_NAV_WAYPOINT, 3.0, 100.0, 30.0),
            item(3, MavCmd::MAV_CMD_NAV_LAND, 0.0, 0.0, 0.0),
        ];
        let mut r = AutoRunner::new(Flavour::Ardupilot);
        v.arm(true, false);
        v.set_mode(Flavour::Ardupilot.custom_mode(Mode::Auto));
        let (mut t, mut reached, mut texts) = (0.0, vec![], vec![]);
        let (mut at_waypoint, mut started) = (None, false);
        while t < 120.0 {
            v.step(0.02);
            t += 0.02;
            for e in r.step(&mut v, &items, 1, ORIGIN, t) {
                match e {
                    AutoEvent::Reached(s) => {
                        if s == 2 {
                            at_waypoint = Some(t);
                        }
                        if s == 3 {
                            assert!(t - at_waypoint.unwrap_or(t) > 3.0, "held param1 s");
                        }
                        reached.push(s);
                    }
                    AutoEvent::Text(x) => texts.push(x),
                    AutoEvent::Current(_) => {}
                }
            }
            if t > 5.0 && !started {
                // On the ground it waits for MISSION_START.
                assert!(v.landed() && reached.is_empty());
                r.start();
                started = true;
            }
        }
        assert_eq!(reached, [1, 2, 3]);
        assert_eq!(texts, ["Mission complete"]);
        assert!(v.landed() && !v.armed());
        assert!(
            v.pos_ned_m().xy().norm() < ACCEPT_RADIUS_M + 0.5,
            "{}",
            v.pos_ned_m()
        );
        let wp = target_ned(&items[2], &v, ORIGIN);
        assert!((wp - Vector3::new(100.0, 0.0, -30.0)).norm() < 0.5, "{wp}");
    }
}
