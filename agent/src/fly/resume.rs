//! Taking over an airborne vehicle to resume a journaled mission (`fly --resume`): the stage
//! that replaces "start position → take off" when the vehicle is already flying.

use tokio::time::Instant;

use planner::env::EnvConfig;
use planner::mission::MissionParams;

use crate::flavour::{Flavour, Mode};
use crate::frame::heading_enu_rad;
use crate::link::VehicleLink;
use crate::supervisor::Supervisor;

use super::error::FlyError;
use super::flight::Flight;

/// Above its EKF origin by at least this, the vehicle counts as airborne, m.
const AIRBORNE_M: f64 = 2.0;

impl<L: VehicleLink> Flight<L> {
    /// Takes control of the airborne vehicle where it is: it must be armed, off the ground and
    /// in our mode (GUIDED / OFFBOARD) or holding (LOITER / HOLD: where the autopilot's
    /// failsafe put it when the agent died); any other mode is someone else's, and is refused.
    /// Returns the supervisor for the mission loop.
    pub(super) async fn take_over(
        &self,
        fl: Flavour,
        p: &MissionParams,
        env: &EnvConfig,
    ) -> Result<Supervisor, FlyError> {
        let cfg = self.cfg;
        let wait_s = cfg.position_timeout_s;
        if !self
            .wait_until(wait_s, |s| s.local.is_some() && s.last_hb.is_some())
            .await
        {
            return Err(FlyError::NoPosition(wait_s));
        }
        let (armed, mode, view) = {
            let s = self.s();
            (
                s.armed,
                s.mode(),
                s.view(Instant::now(), cfg.telemetry_stale_s),
            )
        };
        let view = view.ok_or(FlyError::NoPosition(cfg.telemetry_stale_s))?;
        let height_m = view.pos_enu_m.z - self.s().frame.origin_enu_m().z;
        if !armed || height_m < AIRBORNE_M {
            return Err(FlyError::ResumeRefused(format!(
                "the vehicle is not flying (armed: {armed}, {height_m:.1} m above its EKF origin)"
            )));
        }
        if !matches!(mode, Mode::Guided | Mode::Loiter) {
            return Err(FlyError::ResumeRefused(format!(
                "the vehicle is in {mode}, someone else's mode (resume takes over from {} or {})",
                Mode::Guided,
                Mode::Loiter
            )));
        }
        let mut sup_cfg = cfg.supervisor(p, env);
        sup_cfg.airframe_a_max_mps2 = self.s().airframe_a_max_mps2;
        sup_cfg.lag_s += self.s().round_trip_s();
        let mut sup = Supervisor::new(sup_cfg);
        sup.reset_to(view.vel_enu_mps);
        if fl == Flavour::Px4 {
            // OFFBOARD needs the stream first; hold where it is meanwhile.
            let yaw = heading_enu_rad(self.s().yaw_ned_rad);
            self.s().publish_standing_hold(yaw, p.p_max_dbm);
            self.s().authority.take_control();
            self.sleep(cfg.offboard_prestream_s).await;
        }
        if mode != Mode::Guided {
            self.set_mode(Mode::Guided).await?;
        }
        self.s().expected = Some(Mode::Guided);
        Ok(sup)
    }
}
