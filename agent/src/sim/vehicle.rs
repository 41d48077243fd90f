//! The simulated aircraft and its autopilot's rules, free of I/O: a point mass in LOCAL_NED whose
//! velocity follows the commanded one through a first-order response (time constant `tau_s`)
//! limited to a_max and V_max (the planner's limits, eqs. 13f–13g), plus each flavour's rules for
//! modes, arming, takeoff, landing and velocity setpoints:
//!
//! - ArduPilot: setpoints only in GUIDED while airborne; a velocity is held for GUID_TIMEOUT
//!   (3 s) and then the vehicle stops; arming needs a position estimate (an EKF origin);
//!   NAV_TAKEOFF in GUIDED and armed climbs to param7 m above home; auto-disarm 10 s after arming
//!   on the ground without a takeoff.
//! - PX4: OFFBOARD is refused without a live setpoint stream (one in the last 0.5 s); in OFFBOARD a
//!   stream gap over COM_OF_LOSS_T (1 s) switches to AUTO.LOITER (hold), as COM_OBL_RC_ACT's
//!   default does; NAV_TAKEOFF (param7 AMSL, NaN: MIS_TAKEOFF_ALT 2.5 m) or the mode AUTO.TAKEOFF
//!   climbs once armed and then holds in AUTO.LOITER; takeoff by OFFBOARD velocity works too.
//! - Both: setpoints are velocity-only or position-only (any other type mask is not followed
//!   and says so in [`SetpointRecord::supported`]); LAND descends and disarms on touchdown; RTL
//!   flies home at `rtl_speed_mps` and lands; AUTO holds until the mission runner
//!   ([`super::auto`]) gives it a target through [`VehicleSim::goto`], [`VehicleSim::climb_to`]
//!   and [`VehicleSim::land`].

use nalgebra::Vector3;

use planner::geodesy::GeoPoint;
use planner::kinematics::wrap_pi;

pub use super::airframe::{
    CommandOutcome, LandedState, SetpointRecord, VehicleConfig, VehicleEvents,
};

use crate::flavour::{Flavour, Mode, PX4_AUTO_TAKEOFF};

/// PX4's MIS_TAKEOFF_ALT default, m above home: its takeoff height when NAV_TAKEOFF gives none.
pub const PX4_TAKEOFF_ALT_M: f64 = 2.5;

/// What the vehicle is trying to do.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Target {
    Hold,
    Velocity {
        vel_ned_mps: Vector3<f64>,
        yaw_rad: Option<f64>,
        at_s: f64,
    },
    Takeoff {
        alt_m: f64,
    },
    /// Fly to a point (a position setpoint, a mission waypoint) at up to `speed_mps`.
    Position {
        pos_ned_m: Vector3<f64>,
        speed_mps: f64,
        yaw_rad: Option<f64>,
    },
    Land,
    Rtl,
}

/// The position loop of a target approach: speed `d / (4τ)` makes the first-order velocity
/// response critically damped (`τ·s² + s + 1/(4τ)` has a double root), so the vehicle arrives
/// without overshoot.
fn approach_speed(d_m: f64, tau_s: f64) -> f64 {
    d_m.max(0.0) / (4.0 * tau_s.max(1e-3))
}

/// The simulated vehicle.
#[derive(Debug, Clone)]
pub struct VehicleSim {
    cfg: VehicleConfig,
    t_s: f64,
    pos_ned: Vector3<f64>,
    vel_ned: Vector3<f64>,
    yaw_rad: f64,
    armed: bool,
    armed_at_s: f64,
    custom_mode: u32,
    target: Target,
    last_setpoint_s: f64,
    origin: Option<GeoPoint>,
    home_ned: Vector3<f64>,
    events: VehicleEvents,
    texts: Vec<String>,
    /// PX4: the height above home a takeoff will climb to once armed.
    takeoff_pending_m: Option<f64>,
    /// Time spent armed, s.
    armed_s: f64,
    /// `events.takeoffs` when last armed (auto-disarm: no takeoff since arming).
    takeoffs_at_arm: u64,
}

/// The type-mask bits that must be set (ignored) for a velocity setpoint: position and
/// acceleration (and force); for a position setpoint: velocity and acceleration.
const IGNORE_POS_ACC: u16 = 0b0000_0001_1100_0111;
const IGNORE_VEL_ACC: u16 = 0b0000_0001_1111_1000;
const IGNORE_POS: u16 = 0b111;
const IGNORE_YAW: u16 = 1024;

impl VehicleSim {
    pub fn new(cfg: VehicleConfig) -> Self {
        let start_mode = cfg.flavour.custom_mode(match cfg.flavour {
            Flavour::Ardupilot => Mode::Manual,
            Flavour::Px4 => Mode::Manual,
        });
        let boot = Vector3::from(cfg.boot_pos_ned_m);
        VehicleSim {
            cfg,
            t_s: 0.0,
            pos_ned: boot,
            vel_ned: Vector3::zeros(),
            yaw_rad: 0.0,
            armed: false,
            armed_at_s: 0.0,
            custom_mode: start_mode,
            target: Target::Hold,
            last_setpoint_s: f64::NEG_INFINITY,
            origin: cfg.origin,
            home_ned: boot,
            events: VehicleEvents::default(),
            texts: vec![],
            takeoff_pending_m: None,
            armed_s: 0.0,
            takeoffs_at_arm: 0,
        }
    }

    pub fn flavour(&self) -> Flavour {
        self.cfg.flavour
    }
    pub fn config(&self) -> VehicleConfig {
        self.cfg
    }
    /// New limits and timeouts (a parameter set); the state is kept.
    pub fn set_config(&mut self, cfg: VehicleConfig) {
        self.cfg = cfg;
    }
    pub fn time_s(&self) -> f64 {
        self.t_s
    }
    pub fn pos_ned_m(&self) -> Vector3<f64> {
        self.pos_ned
    }
    pub fn vel_ned_mps(&self) -> Vector3<f64> {
        self.vel_ned
    }
    pub fn yaw_rad(&self) -> f64 {
        self.yaw_rad
    }
    pub fn armed(&self) -> bool {
        self.armed
    }
    pub fn custom_mode(&self) -> u32 {
        self.custom_mode
    }
    pub fn mode(&self) -> Mode {
        self.cfg.flavour.decode_mode(self.custom_mode)
    }
    pub fn origin(&self) -> Option<GeoPoint> {
        self.origin
    }
    pub fn home_ned_m(&self) -> Vector3<f64> {
        self.home_ned
    }
    pub fn events(&self) -> VehicleEvents {
        self.events
    }
    /// On the ground (within 5 cm).
    pub fn landed(&self) -> bool {
        self.pos_ned.z >= -0.05
    }
    /// Time spent armed, s.
    pub fn armed_s(&self) -> f64 {
        self.armed_s
    }
    pub fn landed_state(&self) -> LandedState {
        match (self.landed(), self.armed, self.target) {
            (true, false, _) => LandedState::OnGround,
            (_, true, Target::Takeoff { .. }) => LandedState::Takeoff,
            (false, _, Target::Land) => LandedState::Landing,
            (true, _, _) => LandedState::OnGround,
            (false, _, _) => LandedState::InAir,
        }
    }

    /// STATUSTEXTs raised since the last call.
    pub fn take_texts(&mut self) -> Vec<String> {
        std::mem::take(&mut self.texts)
    }

    /// SET_GPS_GLOBAL_ORIGIN: taken only while there is none (an EKF origin, once set, stays,
    /// as in ArduPilot). Returns the origin in use.
    pub fn set_origin(&mut self, origin: GeoPoint) -> GeoPoint {
        *self.origin.get_or_insert(origin)
    }

    /// A mode change from outside the command protocol (the pilot's switch, a failsafe).
    pub fn force_mode(&mut self, mode: Mode) {
        self.enter_mode(self.cfg.flavour.custom_mode(mode));
    }

    fn enter_mode(&mut self, custom: u32) {
        self.custom_mode = custom;
        self.target = match self.mode() {
            Mode::Land => Target::Land,
            Mode::Rtl => Target::Rtl,
            _ => Target::Hold,
        };
        if self.px4_taking_off() {
            self.takeoff_pending_m.get_or_insert(PX4_TAKEOFF_ALT_M);
            self.start_pending_takeoff();
        } else {
            self.takeoff_pending_m = None;
        }
    }

    fn px4_taking_off(&self) -> bool {
        self.cfg.flavour == Flavour::Px4 && self.custom_mode == PX4_AUTO_TAKEOFF
    }

    /// PX4 AUTO.TAKEOFF: the climb starts once armed.
    fn start_pending_takeoff(&mut self) {
        if self.armed
            && let Some(alt_m) = self.takeoff_pending_m.take()
        {
            self.climb_to(alt_m);
        }
    }

    /// Climbs to `alt_m` above home where it is (a takeoff; the mission runner's too).
    pub fn climb_to(&mut self, alt_m: f64) {
        self.target = Target::Takeoff { alt_m };
        self.events.takeoffs += 1;
    }

    /// Flies to `pos_ned_m` at up to `speed_mps` (at most V_max) and holds there.
    pub fn goto(&mut self, pos_ned_m: Vector3<f64>, speed_mps: f64) {
        self.target = Target::Position {
            pos_ned_m,
            speed_mps: speed_mps.min(self.cfg.limits.v_max_mps),
            yaw_rad: None,
        };
    }

    /// Descends where it is and disarms on touchdown.
    pub fn land(&mut self) {
        self.target = Target::Land;
    }

    fn stream_live(&self) -> bool {
        self.t_s - self.last_setpoint_s <= 0.5
    }

    /// MAV_CMD_DO_SET_MODE (or SET_MODE) asking for `custom`.
    pub fn set_mode(&mut self, custom: u32) -> CommandOutcome {
        let mode = self.cfg.flavour.decode_mode(custom);
        let px4_takeoff = self.cfg.flavour == Flavour::Px4 && custom == PX4_AUTO_TAKEOFF;
        if matches!(mode, Mode::Other(_)) && !px4_takeoff {
            return CommandOutcome::no(4, "Mode change failed: unknown mode");
        }
        if custom == self.custom_mode {
            // Already there: both autopilots accept and change nothing.
            return CommandOutcome::ok();
        }
        if self.cfg.flavour == Flavour::Px4 && mode == Mode::Guided && !self.stream_live() {
            return CommandOutcome::no(2, "Switching to Offboard rejected: no offboard signal");
        }
        self.enter_mode(custom);
        CommandOutcome::ok()
    }

    /// MAV_CMD_COMPONENT_ARM_DISARM.
    pub fn arm(&mut self, arm: bool, force: bool) -> CommandOutcome {
        if arm {
            if self.armed {
                return CommandOutcome::ok();
            }
            if self.origin.is_none() && !force {
                return CommandOutcome::no(
                    2,
                    match self.cfg.flavour {
                        Flavour::Ardupilot => "PreArm: Need Position Estimate",
                        Flavour::Px4 => "Arming denied: no global position",
                    },
                );
            }
            self.armed = true;
            self.armed_at_s = self.t_s;
            self.takeoffs_at_arm = self.events.takeoffs;
            self.home_ned = self.pos_ned;
            self.start_pending_takeoff();
            CommandOutcome::ok()
        } else {
            if !self.landed() && !force {
                return CommandOutcome::no(2, "Disarming denied: not landed");
            }
            self.armed = false;
            CommandOutcome::ok()
        }
    }

    /// MAV_CMD_NAV_TAKEOFF with its param7: ArduPilot climbs to param7 m above home (GUIDED,
    /// armed); PX4 switches to AUTO.TAKEOFF and climbs to param7 m AMSL (NaN: 2.5 m above home)
    /// once armed.
    pub fn takeoff(&mut self, param7: f64) -> CommandOutcome {
        if self.cfg.flavour == Flavour::Px4 {
            let Some(origin) = self.origin else {
                return CommandOutcome::no(4, "Takeoff denied: no global position");
            };
            let home_amsl_m = origin.alt_m - self.home_ned.z;
            let alt_m = if param7.is_finite() {
                param7 - home_amsl_m
            } else {
                PX4_TAKEOFF_ALT_M
            };
            if alt_m <= 0.0 {
                return CommandOutcome::no(4, "Takeoff denied: altitude below home");
            }
            // The height first: entering the mode starts the climb when armed.
            self.takeoff_pending_m = Some(alt_m);
            if self.custom_mode == PX4_AUTO_TAKEOFF {
                self.start_pending_takeoff();
            } else {
                self.enter_mode(PX4_AUTO_TAKEOFF);
            }
            return CommandOutcome::ok();
        }
        if self.mode() != Mode::Guided {
            return CommandOutcome::no(4, "Takeoff: not in GUIDED");
        }
        if !self.armed {
            return CommandOutcome::no(4, "Takeoff: not armed");
        }
        if !param7.is_finite() || param7 <= 0.0 {
            return CommandOutcome::no(4, "Takeoff: bad altitude");
        }
        self.climb_to(param7);
        CommandOutcome::ok()
    }

    /// SET_POSITION_TARGET_LOCAL_NED: velocity only or position only (the type mask). Returns
    /// the record (accepted or not).
    pub fn setpoint(
        &mut self,
        pos_ned_m: [f32; 3],
        vel_ned_mps: [f32; 3],
        yaw_rad: f32,
        type_mask: u16,
        frame: u8,
    ) -> SetpointRecord {
        self.last_setpoint_s = self.t_s;
        let vec = |a: [f32; 3]| Vector3::new(f64::from(a[0]), f64::from(a[1]), f64::from(a[2]));
        let (p, v) = (vec(pos_ned_m), vec(vel_ned_mps));
        let velocity_only = type_mask & IGNORE_POS_ACC == IGNORE_POS_ACC;
        let position_only =
            type_mask & IGNORE_VEL_ACC == IGNORE_VEL_ACC && type_mask & IGNORE_POS == 0;
        let supported = velocity_only || position_only;
        let yaw =
            (type_mask & IGNORE_YAW == 0 && yaw_rad.is_finite()).then_some(f64::from(yaw_rad));
        let mode_ok = match self.cfg.flavour {
            Flavour::Ardupilot => self.mode() == Mode::Guided && self.armed && !self.landed(),
            Flavour::Px4 => self.mode() == Mode::Guided && self.armed,
        };
        let accepted = frame == 1 && supported && mode_ok;
        if accepted {
            let used = if velocity_only { v } else { p };
            // ArduPilot stops on NaN or absurd values; so do we, for both.
            let sane = used.iter().all(|x| x.is_finite())
                && (!velocity_only || v.iter().all(|x| x.abs() <= 1000.0));
            self.target = match (sane, velocity_only) {
                (false, _) => Target::Hold,
                (true, true) => Target::Velocity {
                    vel_ned_mps: v,
                    yaw_rad: yaw,
                    at_s: self.t_s,
                },
                (true, false) => Target::Position {
                    pos_ned_m: p,
                    speed_mps: self.cfg.limits.v_max_mps,
                    yaw_rad: yaw,
                },
            };
        }
        SetpointRecord {
            t_s: self.t_s,
            received_s: self.t_s,
            vel_ned_mps: [v.x, v.y, v.z],
            yaw_rad: f64::from(yaw_rad),
            type_mask,
            frame,
            pos_ned_m: [self.pos_ned.x, self.pos_ned.y, self.pos_ned.z],
            accepted,
            supported,
        }
    }

    /// Advances the simulation by `dt_s`.
    pub fn step(&mut self, dt_s: f64) {
        self.t_s += dt_s;
        if self.armed {
            self.armed_s += dt_s;
        }
        let c = self.cfg;
        // Flavour timeouts.
        if let Target::Velocity { at_s, .. } = self.target
            && c.flavour == Flavour::Ardupilot
            && self.t_s - at_s > c.guided_timeout_s
        {
            self.target = Target::Hold;
            self.events.guided_timeouts += 1;
        }
        if c.flavour == Flavour::Px4
            && self.mode() == Mode::Guided
            && self.armed
            && self.t_s - self.last_setpoint_s > c.offboard_loss_s
        {
            self.force_mode(Mode::Loiter);
            self.events.offboard_losses += 1;
            self.texts
                .push("Failsafe: offboard signal lost, holding".into());
        }
        if c.flavour == Flavour::Ardupilot
            && self.armed
            && self.landed()
            && self.events.takeoffs == self.takeoffs_at_arm
            && self.t_s - self.armed_at_s > 10.0
        {
            self.armed = false;
            self.texts
                .push("Disarming: auto-disarm on the ground".into());
        }

        let mut yaw_target = None;
        let cmd = if !self.armed {
            Vector3::zeros()
        } else {
            match self.target {
                Target::Hold => Vector3::zeros(),
                Target::Velocity {
                    vel_ned_mps,
                    yaw_rad,
                    ..
                } => {
                    yaw_target = yaw_rad;
                    vel_ned_mps
                }
                Target::Takeoff { alt_m } => {
                    let up_to_go = alt_m - (self.home_ned.z - self.pos_ned.z);
                    if up_to_go <= 0.05 {
                        self.target = Target::Hold;
                        if self.px4_taking_off() {
                            self.force_mode(Mode::Loiter);
                        }
                        Vector3::zeros()
                    } else {
                        Vector3::new(
                            0.0,
                            0.0,
                            -c.climb_mps.min(approach_speed(up_to_go, c.tau_s)),
                        )
                    }
                }
                Target::Position {
                    pos_ned_m,
                    speed_mps,
                    yaw_rad,
                } => {
                    yaw_target = yaw_rad;
                    let d = pos_ned_m - self.pos_ned;
                    let speed = speed_mps.min(approach_speed(d.norm(), c.tau_s));
                    if d.norm() > 1e-6 {
                        d.normalize() * speed
                    } else {
                        Vector3::zeros()
                    }
                }
                Target::Land => Vector3::new(0.0, 0.0, c.descend_mps),
                Target::Rtl => {
                    let d = self.home_ned - self.pos_ned;
                    let horiz = Vector3::new(d.x, d.y, 0.0);
                    if horiz.norm() > 1.0 {
                        let speed = c.rtl_speed_mps.min(approach_speed(horiz.norm(), c.tau_s));
                        horiz.normalize() * speed
                    } else {
                        self.target = Target::Land;
                        Vector3::new(0.0, 0.0, c.descend_mps)
                    }
                }
            }
        };
        // First-order response, limited as autopilots limit it: horizontally to a_max and V_max
        // (the xy vector), vertically to its own acceleration and V_max.
        let dv = (cmd - self.vel_ned) * (dt_s / c.tau_s.max(dt_s));
        let mut dv_xy = Vector3::new(dv.x, dv.y, 0.0);
        let dv_xy_max = c.limits.a_max_mps2 * dt_s;
        if dv_xy.norm() > dv_xy_max {
            dv_xy *= dv_xy_max / dv_xy.norm();
        }
        let dv_z_max = c.a_max_z_mps2.min(c.limits.a_max_mps2) * dt_s;
        let dv_z = dv.z.clamp(-dv_z_max, dv_z_max);
        self.vel_ned += dv_xy + Vector3::new(0.0, 0.0, dv_z);
        let xy = Vector3::new(self.vel_ned.x, self.vel_ned.y, 0.0);
        if xy.norm() > c.limits.v_max_mps {
            let k = c.limits.v_max_mps / xy.norm();
            self.vel_ned.x *= k;
            self.vel_ned.y *= k;
        }
        self.vel_ned.z = self
            .vel_ned
            .z
            .clamp(-c.limits.v_max_mps, c.limits.v_max_mps);
        self.pos_ned += self.vel_ned * dt_s;
        if self.pos_ned.z >= 0.0 {
            // The ground.
            self.pos_ned.z = 0.0;
            if self.vel_ned.z > 0.0 {
                self.vel_ned.z = 0.0;
            }
            if matches!(self.target, Target::Land) || !self.armed {
                self.vel_ned = Vector3::zeros();
            }
            if matches!(self.target, Target::Land) && self.armed {
                self.armed = false;
                self.events.landings += 1;
                self.texts.push("Land complete, disarmed".into());
            }
        }
        // Yaw towards the target (or along a fast horizontal velocity without one).
        let want = yaw_target.or_else(|| {
            let h = Vector3::new(self.vel_ned.x, self.vel_ned.y, 0.0);
            (h.norm() > 2.0 && matches!(self.target, Target::Rtl)).then(|| h.y.atan2(h.x))
        });
        if let Some(y) = want {
            let err = wrap_pi(y - self.yaw_rad);
            let max = c.yaw_rate_radps * dt_s;
            self.yaw_rad = wrap_pi(self.yaw_rad + err.clamp(-max, max));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use planner::kinematics::KinematicLimits;

    fn cfg(f: Flavour) -> VehicleConfig {
        VehicleConfig::new(
            f,
            KinematicLimits {
                v_max_mps: 50.0,
                a_max_mps2: 20.0,
            },
            Some(GeoPoint {
                lat_deg: -35.36,
                lon_deg: 149.16,
                alt_m: 584.0,
            }),
        )
    }

    fn run(v: &mut VehicleSim, s: f64) {
        for _ in 0..(s / 0.02).round() as usize {
            v.step(0.02);
        }
    }

    const MASK: u16 = 0x09C7;

    #[test]
    fn ardupilot_guided_takeoff_velocity_timeout_and_land() {
        let mut v = VehicleSim::new(cfg(Flavour::Ardupilot));
        assert_eq!(v.takeoff(50.0).result, 4, "not in GUIDED");
        assert_eq!(v.set_mode(4).result, 0);
        assert_eq!(v.takeoff(50.0).result, 4, "not armed");
        assert_eq!(v.arm(true, false).result, 0);
        assert_eq!(v.takeoff(50.0).result, 0);
        run(&mut v, 10.0);
        assert!((v.pos_ned_m().z + 50.0).abs() < 0.5, "{:?}", v.pos_ned_m());
        let r = v.setpoint([0.0; 3], [10.0, 0.0, 0.0], 0.0, MASK, 1);
        assert!(r.accepted);
        run(&mut v, 2.0);
        assert!((v.vel_ned_mps().x - 10.0).abs() < 0.1);
        // GUID_TIMEOUT: after 3 s without a new setpoint the vehicle stops.
        run(&mut v, 3.0);
        assert_eq!(v.events().guided_timeouts, 1);
        assert!(v.vel_ned_mps().norm() < 0.5, "{:?}", v.vel_ned_mps());
        assert_eq!(v.set_mode(9).result, 0);
        run(&mut v, 10.0);
        assert!(v.landed() && !v.armed());
        assert_eq!(v.events().landings, 1);
    }

    #[test]
    fn ardupilot_ignores_setpoints_outside_guided_and_refuses_to_arm_without_origin() {
        let mut c = cfg(Flavour::Ardupilot);
        c.origin = None;
        let mut v = VehicleSim::new(c);
        assert_eq!(v.arm(true, false).result, 2);
        assert!(v.arm(true, false).text.expect("text").contains("Position"));
        assert!(!v.setpoint([0.0; 3], [1.0, 0.0, 0.0], 0.0, MASK, 1).accepted);
    }

    #[test]
    fn px4_offboard_needs_a_stream_and_falls_back_to_hold() {
        let mut v = VehicleSim::new(cfg(Flavour::Px4));
        let offboard = Flavour::Px4.custom_mode(Mode::Guided);
        assert_eq!(v.set_mode(offboard).result, 2, "no stream yet");
        for _ in 0..20 {
            v.setpoint([0.0; 3], [0.0, 0.0, -5.0], 0.0, MASK, 1);
            run(&mut v, 0.1);
        }
        assert_eq!(v.set_mode(offboard).result, 0);
        assert_eq!(v.arm(true, false).result, 0);
        for _ in 0..30 {
            v.setpoint([0.0; 3], [0.0, 0.0, -5.0], 0.0, MASK, 1);
            run(&mut v, 0.1);
        }
        assert!(v.pos_ned_m().z < -10.0, "climbed: {:?}", v.pos_ned_m());
        run(&mut v, 1.2);
        assert_eq!(v.mode(), Mode::Loiter);
        assert_eq!(v.events().offboard_losses, 1);
    }

    #[test]
    fn velocity_response_respects_the_limits() {
        // Horizontal and vertical apart, as autopilots limit them: a lower vertical limit.
        let mut c = cfg(Flavour::Px4);
        c.a_max_z_mps2 = 3.0;
        let mut v = VehicleSim::new(c);
        for _ in 0..10 {
            v.setpoint([0.0; 3], [0.0, 0.0, 0.0], 0.0, MASK, 1);
            run(&mut v, 0.1);
        }
        v.set_mode(Flavour::Px4.custom_mode(Mode::Guided));
        v.arm(true, false);
        let mut prev = v.vel_ned_mps();
        for _ in 0..200 {
            v.setpoint([0.0; 3], [400.0, 0.0, -30.0], 0.0, MASK, 1);
            v.step(0.02);
            let now = v.vel_ned_mps();
            let d = now - prev;
            assert!(now.xy().norm() <= 50.0 + 1e-9 && now.z.abs() <= 50.0 + 1e-9);
            assert!(d.xy().norm() <= 20.0 * 0.02 + 1e-9, "{d:?}");
            assert!(d.z.abs() <= 3.0 * 0.02 + 1e-9, "{d:?}");
            prev = now;
        }
    }

    #[test]
    fn px4_takeoff_climbs_once_armed_then_holds() {
        let origin = GeoPoint {
            lat_deg: 47.0,
            lon_deg: 8.0,
            alt_m: 500.0,
        };
        let mut c = cfg(Flavour::Px4);
        c.origin = Some(origin);
        let mut v = VehicleSim::new(c);
        // NAV_TAKEOFF to 520 m AMSL (20 m above home) before arming: AUTO.TAKEOFF, on the ground.
        assert_eq!(v.takeoff(520.0).result, 0);
        assert_eq!(v.custom_mode(), PX4_AUTO_TAKEOFF);
        run(&mut v, 2.0);
        assert!(v.landed());
        assert_eq!(v.arm(true, false).result, 0);
        run(&mut v, 10.0);
        assert!((v.pos_ned_m().z + 20.0).abs() < 0.2, "{}", v.pos_ned_m().z);
        assert_eq!(v.mode(), Mode::Loiter, "holds after the climb");
        assert_eq!(v.events().takeoffs, 1);
        // The mode alone takes off to MIS_TAKEOFF_ALT; below home is refused.
        let mut w = VehicleSim::new(c);
        w.arm(true, false);
        assert_eq!(w.set_mode(PX4_AUTO_TAKEOFF).result, 0);
        run(&mut w, 5.0);
        assert!((w.pos_ned_m().z + PX4_TAKEOFF_ALT_M).abs() < 0.2);
        assert_eq!(VehicleSim::new(c).takeoff(400.0).result, 4);
        // NaN: the default height.
        let mut n = VehicleSim::new(c);
        n.arm(true, false);
        assert_eq!(n.takeoff(f64::NAN).result, 0);
        run(&mut n, 5.0);
        assert!((n.pos_ned_m().z + PX4_TAKEOFF_ALT_M).abs() < 0.2);
    }

    #[test]
    fn position_setpoints_are_flown_and_other_masks_are_not() {
        let mut v = VehicleSim::new(cfg(Flavour::Ardupilot));
        v.set_mode(Flavour::Ardupilot.custom_mode(Mode::Guided));
        v.arm(true, true);
        v.takeoff(10.0);
        run(&mut v, 5.0);
        let pos_only = 0x0DF8;
        let r = v.setpoint([30.0, -20.0, -10.0], [0.0; 3], 0.0, pos_only, 1);
        assert!(r.accepted && r.supported);
        run(&mut v, 15.0);
        assert!(
            (v.pos_ned_m() - Vector3::new(30.0, -20.0, -10.0)).norm() < 0.5,
            "{}",
            v.pos_ned_m()
        );
        let accel_only = 0x0C3F;
        let r = v.setpoint([0.0; 3], [0.0; 3], 0.0, accel_only, 1);
        assert!(!r.accepted && !r.supported);
        // Re-entering the mode in force keeps the target.
        let here = v.pos_ned_m();
        v.setpoint([0.0, 0.0, -10.0], [0.0; 3], 0.0, pos_only, 1);
        assert_eq!(
            v.set_mode(Flavour::Ardupilot.custom_mode(Mode::Guided))
                .result,
            0
        );
        run(&mut v, 10.0);
        assert!((v.pos_ned_m() - here).norm() > 20.0);
    }
}
