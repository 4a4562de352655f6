//! What an FMI instance of this library runs: a built-in plant model
//! ([`PlantInstance`]) or the MPPI controller ([`ControllerInstance`]), chosen by
//! the GUID / instantiation token. The FMI 2.0 and 3.0 adapters call only
//! [`FmuInstance`], so both kinds share every exported function.

use crate::controller::{ControllerInstance, CtrlSnapshot};
use crate::error::{FmuError, Result};
use crate::lifecycle::Lifecycle;
use crate::plant::{PlantInstance, PlantSnapshot};
use crate::xml::{parse_guid, time_value_reference};
use std::path::PathBuf;

/// A plant or a controller instance.
#[derive(Debug)]
pub enum FmuInstance {
    /// A built-in model as a plant.
    Plant(PlantInstance),
    /// The MPPI controller.
    Controller(Box<ControllerInstance>),
}

/// The value behind an FMU state pointer.
#[derive(Debug, Clone, PartialEq)]
pub enum InstanceSnapshot {
    /// Of a plant.
    Plant(PlantSnapshot),
    /// Of a controller.
    Controller(Box<CtrlSnapshot>),
}

impl InstanceSnapshot {
    /// Serialized bytes.
    pub fn to_bytes(&self) -> Vec<u8> {
        match self {
            InstanceSnapshot::Plant(s) => s.to_bytes(),
            InstanceSnapshot::Controller(s) => s.to_bytes(),
        }
    }

    /// Serialized size.
    pub fn serialized_size(&self) -> usize {
        match self {
            InstanceSnapshot::Plant(s) => s.serialized_size(),
            InstanceSnapshot::Controller(s) => s.serialized_size(),
        }
    }
}

/// The directory behind an FMI resource location: a `file:` URI (FMI 2.0;
/// `file:///p`, `file:/p`, `file://localhost/p`, percent-escapes decoded) or
/// a plain path (FMI 3.0).
pub fn resource_dir(location: &str) -> PathBuf {
    let rest = if let Some(r) = location.strip_prefix("file://localhost") {
        r
    } else if let Some(r) = location.strip_prefix("file://") {
        r
    } else if let Some(r) = location.strip_prefix("file:") {
        r
    } else {
        return PathBuf::from(location);
    };
    let b = rest.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        let hex = |c: u8| (c as char).to_digit(16);
        if b[i] == b'%' && i + 2 < b.len() {
            if let (Some(h), Some(l)) = (hex(b[i + 1]), hex(b[i + 2])) {
                out.push((h * 16 + l) as u8);
                i += 3;
                continue;
            }
        }
        out.push(b[i]);
        i += 1;
    }
    PathBuf::from(String::from_utf8_lossy(&out).into_owned())
}

impl FmuInstance {
    /// The instance a GUID / instantiation token names; a controller reads
    /// its resources from `resources`. `term` is what the caller's FMI
    /// version calls the token ("GUID", "instantiation token").
    pub fn instantiate(token: &str, resources: Option<&str>, term: &'static str) -> Result<Self> {
        if token.starts_with("hetbo:1:mppi:") {
            let loc = resources.filter(|r| !r.is_empty()).ok_or_else(|| {
                FmuError::Resource(
                    "no resource location was given; the controller's controller.json and scripts are in the FMU's resources/".into(),
                )
            })?;
            let dir = resource_dir(loc);
            return Ok(FmuInstance::Controller(Box::new(ControllerInstance::load(
                &dir, token, term,
            )?)));
        }
        let (model, state_support) = parse_guid(token).map_err(|e| match e {
            FmuError::BadGuid { token, .. } => FmuError::BadGuid { term, token },
            e => e,
        })?;
        Ok(FmuInstance::Plant(PlantInstance::new(model, state_support)))
    }

    /// Phase, time and stop time.
    pub fn life(&self) -> &Lifecycle {
        match self {
            FmuInstance::Plant(i) => &i.life,
            FmuInstance::Controller(c) => &c.life,
        }
    }

    fn life_mut(&mut self) -> &mut Lifecycle {
        match self {
            FmuInstance::Plant(i) => &mut i.life,
            FmuInstance::Controller(c) => &mut c.life,
        }
    }

    /// Simulation time.
    pub fn time(&self) -> f64 {
        self.life().time
    }

    /// FMI 3.0's `time` value reference.
    pub fn time_vr(&self) -> u32 {
        match self {
            FmuInstance::Plant(i) => time_value_reference(&i.model),
            FmuInstance::Controller(c) => c.time_vr(),
        }
    }

    /// One past FMI 3.0's last value reference: `time`'s + 1, and after it
    /// the controller's task parameters.
    pub fn vr_end(&self) -> u32 {
        match self {
            FmuInstance::Plant(_) => self.time_vr() + 1,
            FmuInstance::Controller(c) => c.vr_end(),
        }
    }

    /// Get one real.
    pub fn get(&self, vr: u32) -> Result<f64> {
        match self {
            FmuInstance::Plant(i) => i.get(vr),
            FmuInstance::Controller(c) => c.get(vr),
        }
    }

    /// Set one real.
    pub fn set(&mut self, vr: u32, v: f64) -> Result<()> {
        match self {
            FmuInstance::Plant(i) => i.set(vr, v),
            FmuInstance::Controller(c) => c.set(vr, v),
        }
    }

    /// Get one integer (the controller's horizon, rollouts, seed).
    pub fn get_int(&self, vr: u32) -> Result<u64> {
        match self {
            FmuInstance::Plant(_) => Err(FmuError::NoSuchType("integer")),
            FmuInstance::Controller(c) => c.get_int(vr),
        }
    }

    /// Set one integer.
    pub fn set_int(&mut self, vr: u32, v: i128) -> Result<()> {
        match self {
            FmuInstance::Plant(_) => Err(FmuError::NoSuchType("integer")),
            FmuInstance::Controller(c) => c.set_int(vr, v),
        }
    }

    /// Setup experiment.
    pub fn setup(&mut self, start: f64, stop: Option<f64>) -> Result<()> {
        self.life_mut().setup(start, stop)
    }

    /// Enter initialization mode.
    pub fn enter_init(&mut self) -> Result<()> {
        self.life_mut().enter_init()
    }

    /// Exit initialization mode.
    pub fn exit_init(&mut self) -> Result<()> {
        match self {
            FmuInstance::Plant(i) => i.exit_init(),
            FmuInstance::Controller(c) => c.exit_init(),
        }
    }

    /// Terminate.
    pub fn terminate(&mut self) -> Result<()> {
        self.life_mut().terminate()
    }

    /// Reset to the instantiated state.
    pub fn reset(&mut self) -> Result<()> {
        match self {
            FmuInstance::Plant(i) => {
                i.reset();
                Ok(())
            }
            FmuInstance::Controller(c) => c.reset(),
        }
    }

    /// One communication step.
    pub fn do_step(&mut self, current: f64, h: f64) -> Result<()> {
        match self {
            FmuInstance::Plant(i) => i.do_step(current, h),
            FmuInstance::Controller(c) => c.do_step(current, h),
        }
    }

    /// Whether FMU state functions are allowed (controllers always allow them).
    pub fn check_serialize(&self, op: &'static str) -> Result<()> {
        match self {
            FmuInstance::Plant(i) => i.check_serialize(op),
            FmuInstance::Controller(_) => Ok(()),
        }
    }

    /// The FMU state.
    pub fn snapshot(&self) -> Result<InstanceSnapshot> {
        match self {
            FmuInstance::Plant(i) => Ok(InstanceSnapshot::Plant(i.snapshot()?)),
            FmuInstance::Controller(c) => Ok(InstanceSnapshot::Controller(Box::new(c.snapshot()))),
        }
    }

    /// Restores an FMU state of this instance's kind.
    pub fn restore(&mut self, s: &InstanceSnapshot) -> Result<()> {
        match (self, s) {
            (FmuInstance::Plant(i), InstanceSnapshot::Plant(s)) => i.restore(s),
            (FmuInstance::Controller(c), InstanceSnapshot::Controller(s)) => c.restore(s),
            _ => Err(FmuError::BadSerializedState(
                "a plant's state given to a controller, or the reverse".into(),
            )),
        }
    }

    /// Parses serialized bytes of an FMU state of this instance.
    pub fn snapshot_from_bytes(&self, bytes: &[u8]) -> Result<InstanceSnapshot> {
        match self {
            FmuInstance::Plant(i) => Ok(InstanceSnapshot::Plant(PlantSnapshot::from_bytes(
                &i.model, bytes,
            )?)),
            FmuInstance::Controller(c) => Ok(InstanceSnapshot::Controller(Box::new(
                c.snapshot_from_bytes(bytes)?,
            ))),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn resource_locations_become_paths() {
        assert_eq!(
            resource_dir("file:///tmp/a%20b/res/"),
            PathBuf::from("/tmp/a b/res/")
        );
        assert_eq!(resource_dir("file:/tmp/x"), PathBuf::from("/tmp/x"));
        assert_eq!(
            resource_dir("file://localhost/tmp/x"),
            PathBuf::from("/tmp/x")
        );
        assert_eq!(resource_dir("/tmp/y/"), PathBuf::from("/tmp/y/"));
        assert_eq!(resource_dir("file:///tmp/100%"), PathBuf::from("/tmp/100%"));
    }
}
