#include "net/tls.h"

#include <openssl/bio.h>
#include <openssl/err.h>
#include <openssl/pem.h>
#include <openssl/x509.h>

#include <cerrno>
#include <cstring>
#include <fstream>
#include <memory>
#include <sstream>

namespace sculpt::net {
namespace {

bool read_file(const std::string& path, std::string* out, std::string* why) {
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    *why = std::strerror(errno);
    return false;
  }
  std::ostringstream text;
  text << in.rdbuf();
  *out = text.str();
  return true;
}

// OpenSSL's newest error as text ("" when there is none); clears the queue.
std::string openssl_error() {
  const unsigned long code = ERR_get_error();
  ERR_clear_error();
  if (code == 0) return "";
  char text[256];
  ERR_error_string_n(code, text, sizeof(text));
  return std::string(": ") + text;
}

using Bio = std::unique_ptr<BIO, decltype(&BIO_free)>;
Bio memory_bio(const std::string& bytes) {
  return Bio(BIO_new_mem_buf(bytes.data(), static_cast<int>(bytes.size())), &BIO_free);
}

}  // namespace

bool load_tls_material(const std::string& cert_file, const std::string& key_file, TlsMaterial* out,
                       std::string* error) {
  std::string why;
  TlsMaterial m;
  if (!read_file(cert_file, &m.cert_chain_pem, &why)) {
    *error = "--tls-cert " + cert_file + ": cannot read it: " + why;
    return false;
  }
  if (!read_file(key_file, &m.private_key_pem, &why)) {
    *error = "--tls-key " + key_file + ": cannot read it: " + why;
    return false;
  }
  ERR_clear_error();
  const Bio cert_bio = memory_bio(m.cert_chain_pem);
  std::unique_ptr<X509, decltype(&X509_free)> cert(
      PEM_read_bio_X509(cert_bio.get(), nullptr, nullptr, nullptr), &X509_free);
  if (!cert) {
    *error = "--tls-cert " + cert_file +
             ": no PEM certificate in it (expected -----BEGIN CERTIFICATE-----)" + openssl_error();
    return false;
  }
  const Bio key_bio = memory_bio(m.private_key_pem);
  // note: no passphrase callback: an encrypted key fails here rather than prompting
  std::unique_ptr<EVP_PKEY, decltype(&EVP_PKEY_free)> key(
      PEM_read_bio_PrivateKey(key_bio.get(), nullptr, nullptr, const_cast<char*>("")),
      &EVP_PKEY_free);
  if (!key) {
    *error = "--tls-key " + key_file +
             ": no unencrypted PEM private key in it (expected -----BEGIN PRIVATE KEY-----)" +
             openssl_error();
    return false;
  }
  if (X509_check_private_key(cert.get(), key.get()) != 1) {
    *error = "--tls-key " + key_file + " is not the private key of --tls-cert " + cert_file +
             openssl_error();
    return false;
  }
  *out = std::move(m);
  return true;
}

}  // namespace sculpt::net
