//! `[controller]` of a robot flown by [`crate::control::single_drone::SingleDrone`]:
//! `kind = "single_drone"`, `position = { kp, kd, ki, integral_limit }` (numbers or one
//! per axis x, y, z), `attitude = { kp, kd }` (`K_R`, `K_ω`), `max_tilt` (rad); our
//! defaults ([`SingleDroneParams::default_gains`]) for absent keys.

use super::controller::{controller_err, pid_from};
use super::table::{FieldErr, Tab, err};
use super::{LoadError, RobotFile};
use crate::control::Controller;
use crate::control::single_drone::{SingleDrone, SingleDroneParams};
use crate::model::Model;
use std::borrow::ToOwned;
use std::boxed::Box;
use std::string::ToString;

/// The parameters from the file's `[controller]` table; `file_name` names the file in errors.
pub fn single_drone_params(file: &RobotFile, file_name: &str) -> Result<SingleDroneParams, LoadError> {
    let mut p = SingleDroneParams::default_gains();
    let c = Tab::new(&file.controller, "controller");
    let res: Result<(), FieldErr> = (|| {
        c.keys(&["kind", "position", "attitude", "max_tilt"])?;
        if let Some(t) = c.table("position")? {
            let g = pid_from(&t, 3)?;
            for k in 0..3 {
                p.kp[k] = g.kp[k];
                p.kd[k] = g.kd[k];
                p.ki[k] = g.ki[k];
                p.integral_limit[k] = g.integral_limit[k];
            }
        }
        if let Some(t) = c.table("attitude")? {
            t.keys(&["kp", "kd"])?;
            p.k_attitude = t.opt_num("kp", p.k_attitude)?;
            p.k_rate = t.opt_num("kd", p.k_rate)?;
        }
        p.max_tilt = c.opt_num("max_tilt", p.max_tilt)?;
        if let Err(m) = p.validate() {
            return err("controller", "…", m);
        }
        Ok(())
    })();
    res.map_err(|e| {
        let mut e = controller_err(e);
        e.file = file_name.to_owned();
        e
    })?;
    Ok(p)
}

/// The [`super::LAWS`] builder.
pub(crate) fn build_single_drone(
    file: &RobotFile,
    model: &Model,
    _dt: f64,
    name: &str,
) -> Result<Box<dyn Controller>, LoadError> {
    let p = single_drone_params(file, name)?;
    SingleDrone::new(p, model)
        .map(|c| Box::new(c) as Box<dyn Controller>)
        .map_err(|e| {
            let mut x = controller_err(("controller".into(), "…".into(), e.to_string()));
            x.file = name.to_owned();
            x
        })
}
