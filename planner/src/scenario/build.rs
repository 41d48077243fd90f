//! Building a scenario into a [`World`] (the site, the ground truth, the GUs, the limits and the
//! geofence), and the mission constants and environment of a world.

use std::path::Path;
use std::sync::Arc;

use nalgebra::Vector3;
use rand::{SeedableRng, rngs::StdRng};

use super::spec::SiteSpec;
use super::{Scenario, ScenarioError, World};
use crate::channel::ChannelModel;
use crate::env::{EnvConfig, EnvError, MissionEnv, ModelError};
use crate::kinematics::KinematicLimits;
use crate::mission::MissionParams;
use crate::policy_actions::PolicyActions;
use crate::seed::derive_seed;
use crate::site::Site;
use crate::site::geojson::{GeoJsonOptions, load_geojson_file};
use crate::site::synthetic::SyntheticCity;
use crate::truth::GroundTruth;

impl Scenario {
    /// Builds the site, the ground truth and the GUs.
    pub fn build(&self) -> Result<World, ScenarioError> {
        let site = Arc::new(self.build_site()?);
        let truth = GroundTruth::new(
            site.clone(),
            self.radio.carrier_hz,
            self.channel.truth,
            derive_seed(self.seed, "shadowing"),
        );
        let gus_enu_m = self.place_gus(&site)?;
        Ok(World {
            scenario: self.clone(),
            site,
            truth,
            gus_enu_m,
            a2g: self.channel.a2g_preset.params(),
            limits: KinematicLimits {
                v_max_mps: self.uav.v_max_mps,
                a_max_mps2: self.uav.a_max_mps2,
            },
            fence: self.fence(),
            start_enu_m: Vector3::from(self.uav.start_enu_m),
        })
    }

    /// Every building must lie within one area side of the flight area: a footprint far beyond
    /// it is a wrong origin or a wrong file (and would only cost memory and time).
    fn check_footprints_near_the_area(
        &self,
        file: &Path,
        site: &Site,
    ) -> Result<(), ScenarioError> {
        let x = self.area.size_m;
        for (i, b) in site.buildings().iter().enumerate() {
            let bb = b.bbox();
            let gap = (0..2)
                .map(|k| (-bb.max[k]).max(bb.min[k] - x).max(0.0))
                .fold(0.0, f64::max);
            if gap > x {
                return Err(self.invalid(
                    "site.path",
                    format!(
                        "{} (building {i} lies {:.1} km outside the flight area)",
                        file.display(),
                        gap / 1000.0
                    ),
                    "footprints within one area side of [0, area.size_m]² around the origin `geo`",
                ));
            }
        }
        Ok(())
    }

    fn build_site(&self) -> Result<Site, ScenarioError> {
        match &self.site {
            SiteSpec::Synthetic { preset, seed } => {
                let mut city = SyntheticCity::preset(*preset, self.area.size_m);
                // The paper assumes every roof below the UAV's lowest altitude.
                city.max_height_m = city.max_height_m.min(self.area.h_min_m - 1.0);
                Ok(city.generate(seed.unwrap_or_else(|| derive_seed(self.seed, "site"))))
            }
            SiteSpec::Geojson {
                path,
                default_height_m,
                metres_per_level,
            } => {
                let resolved = if path.is_relative() {
                    self.source.parent().unwrap_or(Path::new(".")).join(path)
                } else {
                    path.clone()
                };
                let opts = GeoJsonOptions {
                    origin: self.origin(),
                    default_height_m: *default_height_m,
                    metres_per_level: *metres_per_level,
                };
                let imported =
                    load_geojson_file(&resolved, &opts).map_err(|source| ScenarioError::Site {
                        path: self.source.clone(),
                        source,
                    })?;
                self.check_footprints_near_the_area(&resolved, &imported.site)?;
                Ok(imported.site)
            }
        }
    }

    fn place_gus(&self, site: &Site) -> Result<Vec<Vector3<f64>>, ScenarioError> {
        let z = self.gus.height_m;
        if let Some(p) = &self.gus.positions_enu_m {
            return Ok(p.iter().map(|q| Vector3::new(q[0], q[1], z)).collect());
        }
        let wanted = self.gus.count.unwrap_or(0);
        let mut rng = StdRng::seed_from_u64(
            self.gus
                .seed
                .unwrap_or_else(|| derive_seed(self.seed, "gus")),
        );
        let mut gus = Vec::with_capacity(wanted);
        while gus.len() < wanted {
            match site.random_street_point(&mut rng, self.area.size_m, 10_000) {
                Some(p) => gus.push(Vector3::new(p[0], p[1], z)),
                None => break,
            }
        }
        if gus.len() < wanted {
            return Err(ScenarioError::GuPlacement {
                path: self.source.clone(),
                placed: gus.len(),
                wanted,
            });
        }
        Ok(gus)
    }
}

impl World {
    /// The planning A2G model of the world: its preset's S-curve at the scenario's carrier.
    pub fn a2g_channel(&self) -> crate::channel::A2gChannel {
        crate::channel::A2gChannel {
            params: self.a2g,
            carrier_hz: self.scenario.radio.carrier_hz,
        }
    }
}

impl MissionParams {
    /// The constants of the mission `world` describes.
    pub fn from_world(world: &World) -> Self {
        let s = &world.scenario;
        MissionParams {
            fence: world.fence,
            limits: world.limits,
            start_enu_m: world.start_enu_m,
            dt_s: s.mission.dt_s,
            t_max_s: s.mission.t_max_s,
            payload_bits: s.mission.payload_bits,
            p_max_dbm: s.radio.p_max_dbm,
            p_min_dbm: s.radio.p_min_dbm,
            bandwidth_hz: s.radio.bandwidth_hz,
            noise_figure_db: s.radio.noise_figure_db,
        }
    }
}

impl<C: ChannelModel> MissionEnv<C> {
    /// A new environment with the world's GUs, already reset; more GUs than `cfg.max_gus` is an
    /// error.
    pub fn new(world: &World, channel: C, cfg: EnvConfig) -> Result<Self, EnvError> {
        MissionEnv::with_params(
            MissionParams::from_world(world),
            world.gus_enu_m.clone(),
            channel,
            cfg,
        )
    }

    /// The environment a policy trains in: `world`'s mission over `channel`, the policy's action
    /// reading, and the model error when given ([`ModelError::training`]). The Rust trainer and
    /// the Python package both build theirs here.
    pub fn for_training(
        world: &World,
        channel: C,
        cfg: EnvConfig,
        actions: PolicyActions,
        error: Option<ModelError>,
    ) -> Result<Self, EnvError> {
        let env = MissionEnv::new(world, channel, cfg)?.with_policy_actions(actions);
        Ok(match error {
            Some(e) => env.with_model_error(e),
            None => env,
        })
    }
}
