//! The second stage: the offline learners, demonstrations in, a policy
//! file out. Behavioral cloning, BC+IRMv1 and V-REx under the reference or
//! DomainBed's schedule ([`bc`]), CCIL ([`ccil`]), invariant prediction on
//! the observation ([`icp`]) and Invariant Behavioral Cloning with its three
//! phases, ibc-inv among them ([`ibc`]), behind one
//! typed layer: a [`Method`], its configuration ([`MethodConfig`]) and its
//! report ([`MethodReport`], whose [`MethodReport::headline`] is what the
//! command line and the sweeps print), trained by one entry point
//! ([`train()`]). A run as a user asks for it (the method, the task, the
//! environments, where the demonstrations come from) is a
//! [`TrainRequest`], which both front ends, `ibc train` and Python's
//! `ibc_gym.agents.train`, prepare the same way.

pub mod bc;
pub mod ccil;
pub mod ibc;
pub mod icp;
mod report;
mod request;
mod train;

pub use crate::data::LearnError;

/// Deserializes a `T` from a JSON object one of whose fields a method
/// fixes (V-REx's penalty `kind`, ibc-inv's `discovery`): `key` is filled
/// with `default` when absent and refused with `refusal` (and the value
/// given) when `accept` says no.
fn with_fixed_field<'de, D, T>(
    deserializer: D,
    key: &str,
    default: serde_json::Value,
    accept: impl Fn(&serde_json::Value) -> bool,
    refusal: &str,
) -> Result<T, D::Error>
where
    D: serde::Deserializer<'de>,
    T: serde::de::DeserializeOwned,
{
    use serde::Deserialize;
    use serde::de::Error;
    let mut fields = serde_json::Map::<String, serde_json::Value>::deserialize(deserializer)?;
    match fields.get(key) {
        None => {
            fields.insert(key.into(), default);
        }
        Some(given) if accept(given) => {}
        Some(given) => return Err(D::Error::custom(format!("{refusal}, got {given}"))),
    }
    serde_json::from_value(serde_json::Value::Object(fields)).map_err(D::Error::custom)
}
pub use crate::policy::Method;
pub use report::{Headline, MethodReport};
pub use request::{DEFAULT_SELECTION_ENV, DemoSource, PreparedRun, TrainRequest};
pub use train::{MethodConfig, Trained, check_width, dataset_family, demonstrations, train, train_with_progress};
