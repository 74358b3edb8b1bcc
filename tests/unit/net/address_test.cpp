#include "metawall/net/address.h"

#include <gtest/gtest.h>
#include <netinet/in.h>

namespace metawall::net {
namespace {

TEST(Address, ParsesTcpUnixAndBareHostPort) {
  auto tcp = parseAddress("tcp:127.0.0.1:7000");
  ASSERT_TRUE(tcp) << tcp.error().message();
  ASSERT_TRUE(std::holds_alternative<TcpAddress>(*tcp));
  EXPECT_EQ(std::get<TcpAddress>(*tcp).host, "127.0.0.1");
  EXPECT_EQ(std::get<TcpAddress>(*tcp).port, 7000);

  auto bare = parseAddress("localhost:0");
  ASSERT_TRUE(bare);
  EXPECT_EQ(std::get<TcpAddress>(*bare).host, "localhost");

  auto v6 = parseAddress("tcp:[::1]:9");
  ASSERT_TRUE(v6);
  EXPECT_EQ(std::get<TcpAddress>(*v6).host, "::1");
  EXPECT_EQ(formatAddress(*v6), "tcp:[::1]:9");

  auto unix_address = parseAddress("unix:/run/metawall/stated.sock");
  ASSERT_TRUE(unix_address);
  EXPECT_EQ(std::get<UnixAddress>(*unix_address).path, "/run/metawall/stated.sock");
  EXPECT_EQ(formatAddress(*unix_address), "unix:/run/metawall/stated.sock");
}

TEST(Address, RejectsMalformedAddressesWithTheirText) {
  for (const char* bad : {"", "tcp:", "tcp:host", "host:", "host:65536", "unix:", ":80", "[::1:80",
                          "tcp:1.2.3.4:-1"}) {
    auto parsed = parseAddress(bad);
    EXPECT_FALSE(parsed) << bad;
    if (!parsed) {
      EXPECT_NE(parsed.error().message().find(bad), std::string::npos) << bad;
    }
  }
}

TEST(Address, ResolvesNumericLiteralsWithoutLookup) {
  auto v4 = resolveHost("127.0.0.1", 80);
  ASSERT_TRUE(v4);
  EXPECT_EQ(v4->family(), AF_INET);
  EXPECT_EQ(v4->port(), 80);
  EXPECT_EQ(v4->toString(), "127.0.0.1:80");
  auto v6 = resolveHostPort("[::1]:81");
  ASSERT_TRUE(v6);
  EXPECT_EQ(v6->family(), AF_INET6);
  EXPECT_EQ(v6->toString(), "[::1]:81");
}

TEST(Address, ResolvesLocalhostToIpv4Loopback) {
  auto a = resolveHost("localhost", 5);
  ASSERT_TRUE(a) << a.error().message();
  EXPECT_EQ(a->toString(), "127.0.0.1:5");
}

// (No test of an unknown name: it would ask DNS, whose speed the test machine does not promise.)
TEST(Address, RejectsEmptyHost) {
  EXPECT_FALSE(resolveHost("", 5));
}

TEST(Address, RejectsUnixPathLongerThanSunPath) {
  EXPECT_TRUE(unixSocketAddress("/tmp/x.sock"));
  auto a = unixSocketAddress("/" + std::string(200, 'a'));
  ASSERT_FALSE(a);
  EXPECT_NE(a.error().message().find("longer than"), std::string::npos);
  auto u = unixSocketAddress("/tmp/x.sock");
  EXPECT_EQ(u->toString(), "unix:/tmp/x.sock");
}

}  // namespace
}  // namespace metawall::net
