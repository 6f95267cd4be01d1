#pragma once
// The TLS material of `sculpt-server serve --tls-cert FILE --tls-key FILE`: one certificate
// chain and its private key, PEM, read and checked once at start so that a bad file fails
// start with a message naming it, before either port listens. Both ports use it: gRPC
// (grpc::SslServerCredentials) and HTTP (HttpServerOptions::tls_cert_pem, Beast over
// OpenSSL). How to make a certificate: docs/server.md, "TLS".

#include <string>

namespace sculpt::net {

struct TlsMaterial {
  std::string cert_chain_pem;  // the server's certificate first, then any intermediates
  std::string private_key_pem;
};

// Reads `cert_file` and `key_file`. False with *error set when a file cannot be read, holds
// no PEM certificate (or private key), or the key is not the certificate's:
// "--tls-cert /etc/x.pem: no PEM certificate in it (expected -----BEGIN CERTIFICATE-----)".
bool load_tls_material(const std::string& cert_file, const std::string& key_file, TlsMaterial* out,
                       std::string* error);

}  // namespace sculpt::net
