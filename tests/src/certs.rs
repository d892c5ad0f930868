//! Test certificates, made by the test: a certificate authority and a
//! router certificate for `localhost` and 127.0.0.1 signed by it, as PEM files
//! (the same that `hbt run --secure` makes for itself).

use std::path::Path;

pub use hbt_deploy::net::secure_run::Certificates as Certs;

/// Writes `ca.pem`, `router.pem` and `router.key` into `dir`.
pub fn make(dir: &Path) -> Certs {
    hbt_deploy::net::secure_run::make_certificates(dir).expect("test certificates")
}
