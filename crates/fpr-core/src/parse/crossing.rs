//! The `[controller]` table of the crossing law (`kind = "crossing"`,
//! [`crate::control::crossing_law`]).
//!
//! ```toml
//! [controller]
//! kind = "crossing"
//! space = "drones"        # "drones" (§5.2.2, default when J_p is square) | "passive" (§5.2.1)
//! # Thresholds on 1/κ(J_p) (E5.11). Defaults: ε = 0.01, n_s = 3 for both blends, the
//! # values of the thesis's Fig. 5.5 (its simulation's values are not printed);
//! # max_sweeps = 30 (ours).
//! crossing = { epsilon = 0.01, n_s = 3.0, kinematics_epsilon = 0.01, kinematics_n_s = 3.0, max_sweeps = 30 }
//! # … and every key of the robot's regular law (two_drone or cascade), read by its reader.
//! ```

use super::controller::{cascade_params, controller_err, two_drone_params};
use super::table::{FieldErr, Tab, err};
use super::{LoadError, RobotFile};
use crate::control::Controller;
use crate::control::cascade::{self, Cascade};
use crate::control::crossing::{Blend, CrossingParams};
use crate::control::crossing_law::{Backend, CrossingLaw, CrossingLawParams, TrackingSpace};
use crate::control::two_drone::TwoDrone;
use crate::model::Model;
use std::borrow::ToOwned;
use std::boxed::Box;
use std::format;
use std::string::ToString;

/// Keys of the crossing law itself (the others belong to the backend law).
const OWN: &[&str] = &["space", "crossing"];

/// Crossing parameters from the file's `[controller]` table (defaults above).
pub fn crossing_params(file: &RobotFile, model: &Model, file_name: &str) -> Result<CrossingLawParams, LoadError> {
    let c = Tab::new(&file.controller, "controller");
    let res: Result<CrossingLawParams, FieldErr> = (|| {
        let square = model.n_force_rows() == model.np();
        let space = match c.opt_string("space")?.as_deref() {
            None if square => TrackingSpace::Drones,
            None => TrackingSpace::Passive,
            Some("drones") => TrackingSpace::Drones,
            Some("passive") => TrackingSpace::Passive,
            Some(o) => return err(&c.f("space"), format!("\"{o}\""), "expected \"drones\" or \"passive\""),
        };
        let mut p = CrossingParams::default();
        if let Some(t) = c.table("crossing")? {
            t.keys(&["epsilon", "n_s", "kinematics_epsilon", "kinematics_n_s", "max_sweeps"])?;
            let d = Blend::THESIS_FIG_5_5;
            p.projection = Blend {
                epsilon: t.opt_num("epsilon", d.epsilon)?,
                n_s: t.opt_num("n_s", d.n_s)?,
            };
            p.kinematics = Blend {
                epsilon: t.opt_num("kinematics_epsilon", p.projection.epsilon)?,
                n_s: t.opt_num("kinematics_n_s", p.projection.n_s)?,
            };
            let s = t.opt_num("max_sweeps", p.max_sweeps as f64)?;
            if !(s >= 1.0 && s.fract() == 0.0 && s <= 1000.0) {
                return err(&t.f("max_sweeps"), s, "expected an integer in 1..=1000");
            }
            p.max_sweeps = s as usize;
            p.validate()
                .map_err(|e| (t.path.clone(), "…".to_owned(), e.to_string()))?;
        }
        Ok(CrossingLawParams { crossing: p, space })
    })();
    res.map_err(|e| {
        let mut e = controller_err(e);
        e.file = file_name.to_owned();
        e
    })
}

/// Builds the crossing law: its own keys, then the backend's (the two-drone controller
/// for two rigid drones, the chapter-2 cascade for spherical drones) from the rest of
/// the table.
pub(crate) fn build_crossing(
    file: &RobotFile,
    model: &Model,
    dt: f64,
    name: &str,
) -> Result<Box<dyn Controller>, LoadError> {
    let p = crossing_params(file, model, name)?;
    let mut rest = file.clone();
    for k in OWN {
        rest.controller.remove(*k);
    }
    let refused = |m: std::string::String| {
        let mut e = controller_err(("controller".into(), "…".into(), m));
        e.file = name.to_owned();
        e
    };
    let backend = if cascade::supports(model) && model.n_spherical() == model.n_drones() {
        let bp = cascade_params(&rest, model, dt, name)?;
        Backend::Cascade(Box::new(Cascade::new(bp, model).map_err(|e| refused(e.to_string()))?))
    } else {
        let bp = two_drone_params(&rest, model, dt, name)?;
        Backend::TwoDrone(Box::new(TwoDrone::new(bp, model).map_err(|e| refused(e.to_string()))?))
    };
    CrossingLaw::new(p, backend, model)
        .map(|c| Box::new(c) as Box<dyn Controller>)
        .map_err(|e| refused(e.to_string()))
}
