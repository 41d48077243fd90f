//! The planning channel as a trait: anything that predicts path loss from a UAV position to every
//! GU in one batched call — the A2G model and the site-specific ground truth here, the CKM (ONNX,
//! run by tract) in the `inference` crate.

use std::sync::Arc;

use nalgebra::Vector3;

use crate::a2g::A2gParams;
use crate::truth::GroundTruth;

/// A channel model: path loss in dB from one UAV position to many GUs.
pub trait ChannelModel: Send + Sync {
    /// Short name for reports (`a2g`, `truth`, `ckm`, ...).
    fn name(&self) -> &str;

    /// Writes the loss in dB from `uav_enu_m` to each of `gus_enu_m` into `loss_db`
    /// (`loss_db.len() == gus_enu_m.len()`).
    fn loss_db_batch(
        &self,
        uav_enu_m: &Vector3<f64>,
        gus_enu_m: &[Vector3<f64>],
        loss_db: &mut [f64],
    );

    /// Writes the loss in dB of each link `k`, from `uavs_enu_m[k]` to `gus_enu_m[k]`, into
    /// `loss_db[k]` (all three the same length): many UAV positions in one call, for a
    /// rehearsed flight ([`crate::homeward::way_home_finishes`]). The default asks
    /// [`Self::loss_db_batch`] once per link; a model with a fixed cost per call (the CKM)
    /// batches them.
    fn loss_db_links(
        &self,
        uavs_enu_m: &[Vector3<f64>],
        gus_enu_m: &[Vector3<f64>],
        loss_db: &mut [f64],
    ) {
        for ((u, g), l) in uavs_enu_m.iter().zip(gus_enu_m).zip(loss_db.iter_mut()) {
            self.loss_db_batch(u, std::slice::from_ref(g), std::slice::from_mut(l));
        }
    }
}

/// The probabilistic A2G model of eq. (3) as a channel.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct A2gChannel {
    pub params: A2gParams,
    pub carrier_hz: f64,
}

impl ChannelModel for A2gChannel {
    fn name(&self) -> &str {
        "a2g"
    }

    fn loss_db_batch(
        &self,
        uav_enu_m: &Vector3<f64>,
        gus_enu_m: &[Vector3<f64>],
        loss_db: &mut [f64],
    ) {
        for (g, l) in gus_enu_m.iter().zip(loss_db.iter_mut()) {
            *l = self.params.mean_loss_db(self.carrier_hz, uav_enu_m, g);
        }
    }
}

impl ChannelModel for GroundTruth {
    fn name(&self) -> &str {
        "truth"
    }

    fn loss_db_batch(
        &self,
        uav_enu_m: &Vector3<f64>,
        gus_enu_m: &[Vector3<f64>],
        loss_db: &mut [f64],
    ) {
        for (g, l) in gus_enu_m.iter().zip(loss_db.iter_mut()) {
            *l = self.loss_db(g, uav_enu_m);
        }
    }
}

impl<T: ChannelModel + ?Sized> ChannelModel for Arc<T> {
    fn name(&self) -> &str {
        (**self).name()
    }

    fn loss_db_batch(
        &self,
        uav_enu_m: &Vector3<f64>,
        gus_enu_m: &[Vector3<f64>],
        loss_db: &mut [f64],
    ) {
        (**self).loss_db_batch(uav_enu_m, gus_enu_m, loss_db)
    }

    fn loss_db_links(
        &self,
        uavs_enu_m: &[Vector3<f64>],
        gus_enu_m: &[Vector3<f64>],
        loss_db: &mut [f64],
    ) {
        (**self).loss_db_links(uavs_enu_m, gus_enu_m, loss_db)
    }
}

impl<T: ChannelModel + ?Sized> ChannelModel for &T {
    fn name(&self) -> &str {
        (**self).name()
    }

    fn loss_db_batch(
        &self,
        uav_enu_m: &Vector3<f64>,
        gus_enu_m: &[Vector3<f64>],
        loss_db: &mut [f64],
    ) {
        (**self).loss_db_batch(uav_enu_m, gus_enu_m, loss_db)
    }

    fn loss_db_links(
        &self,
        uavs_enu_m: &[Vector3<f64>],
        gus_enu_m: &[Vector3<f64>],
        loss_db: &mut [f64],
    ) {
        (**self).loss_db_links(uavs_enu_m, gus_enu_m, loss_db)
    }
}
