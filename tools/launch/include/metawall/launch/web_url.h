// The web handheld's address as a live run (launcher.h "Live") prints it: the base URL phones
// open, from where metawall-webd listens and the port it bound (its port file), a wildcard host
// replaced by an address of this machine that other machines can reach.
#pragma once

#include <cstdint>
#include <string>
#include <string_view>

#include "metawall/core/result.h"

namespace metawall::launch {

// True for a host that means every address: "", "0.0.0.0", "::", "[::]", "*".
bool isWildcardHost(std::string_view host);

// Pure: "http://HOST:PORT" for webd listening on `listen` ("HOST:PORT") at `bound_port`: HOST is
// listen's host, or `this_machine` where that is a wildcard (isWildcardHost); an IPv6 literal in
// brackets. Errors: a listen address that is not HOST:PORT, a bound port of 0.
core::Result<std::string> webBaseUrl(std::string_view listen, uint16_t bound_port,
                                     std::string_view this_machine);

// The first IPv4 address of an interface that is up and not loopback (getifaddrs), in dotted
// form; "127.0.0.1" when there is none.
std::string firstNonLoopbackIpv4();

// Pure: the port metawall-webd bound, from its port file's text (`key=value` lines,
// libs/daemon port_file.h): the value of `listen` (else `http`), a port or HOST:PORT. Errors say
// what the file lacks.
core::Result<uint16_t> webdPortFromFile(std::string_view text);

}  // namespace metawall::launch
