//! Test certificates, made by the test: a certificate authority and a
//! router certificate for `localhost` and 127.0.0.1 signed by it, as PEM files.

use std::path::{Path, PathBuf};

/// The files of [`make`].
pub struct Certs {
    pub ca: PathBuf,
    pub certificate: PathBuf,
    pub private_key: PathBuf,
}

/// Writes `ca.pem`, `router.pem` and `router.key` into `dir`.
pub fn make(dir: &Path) -> Certs {
    use rcgen::{BasicConstraints, CertificateParams, DnType, IsCa, KeyPair};
    let ca_key = KeyPair::generate().expect("CA key");
    let mut ca_params = CertificateParams::new(Vec::<String>::new()).expect("CA params");
    ca_params.is_ca = IsCa::Ca(BasicConstraints::Unconstrained);
    ca_params
        .distinguished_name
        .push(DnType::CommonName, "hbt test CA");
    let ca = ca_params.self_signed(&ca_key).expect("CA certificate");
    let key = KeyPair::generate().expect("router key");
    let mut params = CertificateParams::new(vec!["localhost".to_string(), "127.0.0.1".to_string()])
        .expect("router params");
    params.distinguished_name.push(DnType::CommonName, "localhost");
    let cert = params.signed_by(&key, &ca, &ca_key).expect("router certificate");
    let certs = Certs {
        ca: dir.join("ca.pem"),
        certificate: dir.join("router.pem"),
        private_key: dir.join("router.key"),
    };
    std::fs::write(&certs.ca, ca.pem()).unwrap();
    std::fs::write(&certs.certificate, cert.pem()).unwrap();
    std::fs::write(&certs.private_key, key.serialize_pem()).unwrap();
    certs
}
