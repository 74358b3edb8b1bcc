#include "metawall/daemon/port_file.h"

#include <filesystem>

#include <gtest/gtest.h>

#include "temp_dir.h"

namespace metawall::daemon {
namespace {

TEST(PortFile, RoundTripsEveryLineInOrderWithRepeatedKeys) {
  PortFile ports;
  ports.add("udp", "127.0.0.1:4000");
  ports.add("query", "tcp:127.0.0.1:4001");
  ports.add("query", "unix:/tmp/q.sock");
  ports.add("metrics", "9100");
  EXPECT_EQ(ports.text(),
            "udp=127.0.0.1:4000\nquery=tcp:127.0.0.1:4001\nquery=unix:/tmp/q.sock\nmetrics=9100\n");

  testing::TempDir dir;
  ASSERT_TRUE(ports.write(dir / "ports"));
  auto read = PortFile::read(dir / "ports");
  ASSERT_TRUE(read) << read.error().message();
  EXPECT_EQ(read->entries(), ports.entries());
  EXPECT_EQ(read->get("query"), "tcp:127.0.0.1:4001");
  EXPECT_EQ(read->all("query"),
            (std::vector<std::string>{"tcp:127.0.0.1:4001", "unix:/tmp/q.sock"}));
  EXPECT_EQ(read->port("metrics"), 9100);
  EXPECT_EQ(read->get("listen"), std::nullopt);
  // No temporary file is left beside it.
  EXPECT_EQ(std::distance(std::filesystem::directory_iterator(dir.path()),
                          std::filesystem::directory_iterator()),
            1);
}

TEST(PortFile, PortIsOnlyAWholeNumberUpTo65535) {
  auto ports = PortFile::parse("a=0\nb=65535\nc=65536\nd=12x\ne=\nf=host:1\n");
  ASSERT_TRUE(ports);
  EXPECT_EQ(ports->port("a"), 0);
  EXPECT_EQ(ports->port("b"), 65535);
  EXPECT_EQ(ports->port("c"), std::nullopt);
  EXPECT_EQ(ports->port("d"), std::nullopt);
  EXPECT_EQ(ports->port("e"), std::nullopt);
  EXPECT_EQ(ports->port("f"), std::nullopt);
}

TEST(PortFile, ALineWithoutAKeyIsRefusedWithItsNumber) {
  auto bad = PortFile::parse("listen=1\n\nmetrics 2\n");
  ASSERT_FALSE(bad);
  EXPECT_NE(bad.error().message().find("line 3"), std::string::npos) << bad.error().message();
  EXPECT_FALSE(PortFile::parse("=5\n"));
}

TEST(PortFile, AMissingFileIsAnErrorNamingIt) {
  testing::TempDir dir;
  auto missing = PortFile::read(dir / "nope");
  ASSERT_FALSE(missing);
  EXPECT_NE(missing.error().message().find("nope"), std::string::npos);
}

TEST(PortFile, AnUnwritablePathIsAnErrorNamingIt) {
  PortFile ports;
  ports.add("metrics", "0");
  auto s = ports.write("/nonexistent-dir/ports");
  ASSERT_FALSE(s);
  EXPECT_NE(s.error().message().find("/nonexistent-dir/ports"), std::string::npos);
}

}  // namespace
}  // namespace metawall::daemon
