// CARMEN log reader: the four real logs, plain/gzip/bzip2 giving the same records, refusal of
// malformed lines (with their line numbers) and corrupt streams, scans, poses and weighting.
#include <bzlib.h>
#include <gtest/gtest.h>
#include <sys/stat.h>
#include <zlib.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <fstream>
#include <functional>
#include <memory>
#include <random>
#include <sstream>

#include "gridloc/carmen.hpp"
#include "tests/support/inputs.hpp"

namespace gridloc {
namespace {

constexpr double kPi = 3.14159265358979323846;

std::string CarmenDir() { return testing::DataDir() + "/carmen"; }
std::string Freiburg() { return CarmenDir() + "/freiburg-campus-corrected.log.gz"; }
std::string Intel() { return CarmenDir() + "/intel.clf.bz2"; }
std::string Fr079() { return CarmenDir() + "/fr079.clf.bz2"; }
std::string MitCsail() { return CarmenDir() + "/mit-csail.clf.bz2"; }

bool HaveData() {
  struct stat st;
  for (const std::string& p : {Freiburg(), Intel(), Fr079(), MitCsail()})
    if (stat(p.c_str(), &st) != 0) return false;
  return true;
}

#define SKIP_WITHOUT_DATA() \
  if (!HaveData()) GTEST_SKIP() << "no CARMEN logs in " << CarmenDir()

std::string TempPath(const std::string& name) {
  return ::testing::TempDir() + "gridloc_carmen_" + name;
}

void WritePlain(const std::string& path, const std::string& text) {
  std::ofstream(path, std::ios::binary) << text;
}

void WriteGz(const std::string& path, const std::string& text) {
  gzFile f = gzopen(path.c_str(), "wb");
  ASSERT_NE(f, nullptr);
  ASSERT_EQ(gzwrite(f, text.data(), static_cast<unsigned>(text.size())),
            static_cast<int>(text.size()));
  ASSERT_EQ(gzclose(f), Z_OK);
}

std::string Bz2Bytes(const std::string& text) {
  unsigned int cap = static_cast<unsigned int>(text.size() + text.size() / 100 + 1024);
  std::string out(cap, '\0');
  EXPECT_EQ(BZ2_bzBuffToBuffCompress(&out[0], &cap, const_cast<char*>(text.data()),
                                     static_cast<unsigned int>(text.size()), 9, 0, 0),
            BZ_OK);
  out.resize(cap);
  return out;
}

void WriteBz2(const std::string& path, const std::string& text) {
  FILE* f = std::fopen(path.c_str(), "wb");
  ASSERT_NE(f, nullptr);
  int e = BZ_OK;
  BZFILE* b = BZ2_bzWriteOpen(&e, f, 9, 0, 0);
  ASSERT_EQ(e, BZ_OK);
  BZ2_bzWrite(&e, b, const_cast<char*>(text.data()), static_cast<int>(text.size()));
  ASSERT_EQ(e, BZ_OK);
  BZ2_bzWriteClose(&e, b, 0, nullptr, nullptr);
  ASSERT_EQ(e, BZ_OK);
  std::fclose(f);
}

std::string ReadBytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

// The first `lines` lines of a bzip2-compressed real log.
std::string HeadOfBz2(const std::string& path, int lines) {
  FILE* f = std::fopen(path.c_str(), "rb");
  if (f == nullptr) return {};
  int e = BZ_OK;
  BZFILE* b = BZ2_bzReadOpen(&e, f, 0, 0, nullptr, 0);
  std::string text;
  char buf[1 << 16];
  int seen = 0;
  while (e == BZ_OK && seen < lines) {
    const int got = BZ2_bzRead(&e, b, buf, sizeof(buf));
    for (int i = 0; i < got && seen < lines; ++i) {
      text += buf[i];
      if (buf[i] == '\n') ++seen;
    }
  }
  BZ2_bzReadClose(&e, b);
  std::fclose(f);
  return text;
}

// Runs f and returns the message of the gridloc::Error(kIo) it throws ("" and a failure if none).
std::string IoErrorOf(const std::function<void()>& f) {
  try {
    f();
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ErrorCode::kIo) << e.what();
    return e.what();
  }
  ADD_FAILURE() << "no gridloc::Error thrown";
  return "";
}

std::string ParseError(const std::string& text) {
  return IoErrorOf([&] { CarmenLog::Parse(text, "synthetic.clf"); });
}

// A small well-formed log: a header, PARAMs, then ODOM and FLASER lines alternating with a clock
// starting at t0 (10 Hz). FLASER k is on line FlaserLine(k).
struct SyntheticLog {
  int scans = 6;
  int readings = 8;
  double t0 = 1000.0;
  std::string Text() const {
    std::string s = "# CARMEN Logfile\n# ODOM x y theta tv rv accel\n";
    s += "PARAM robot_front_laser_max 81.9 1000.0 host 0.0\n";
    s += "PARAM robot_use_laser on 1000.0 host 0.0\n";
    for (int k = 0; k < scans; ++k) s += OdomLine(k) + "\n" + FlaserLine(k) + "\n";
    return s;
  }
  static int LineOfFlaser(int k) { return 5 + 2 * k + 1; }
  static int LineOfOdom(int k) { return 5 + 2 * k; }
  std::string Stamp(double t) const {
    char b[64];
    std::snprintf(b, sizeof(b), "%.6f host %.6f", t, t - t0);
    return b;
  }
  std::string OdomLine(int k) const {
    char b[128];
    std::snprintf(b, sizeof(b), "ODOM %.6f %.6f %.6f 0.5 0.1 0 ", 0.05 * k, 0.01 * k, 0.02 * k);
    return b + Stamp(t0 + 0.1 * k);
  }
  std::string FlaserLine(int k) const {
    std::string s = "FLASER " + std::to_string(readings);
    for (int i = 0; i < readings; ++i) s += " " + std::to_string(1.0 + 0.25 * i + 0.01 * k);
    char b[128];
    std::snprintf(b, sizeof(b), " %.6f %.6f %.6f %.6f %.6f %.6f ", 0.05 * k, 0.01 * k, 0.02 * k,
                  0.05 * k, 0.01 * k, 0.02 * k);
    return s + b + Stamp(t0 + 0.1 * k + 0.05);
  }
};

std::vector<std::string> Lines(const std::string& text) {
  std::vector<std::string> out;
  std::istringstream in(text);
  std::string l;
  while (std::getline(in, l)) out.push_back(l);
  return out;
}

std::string Join(const std::vector<std::string>& lines) {
  std::string s;
  for (const std::string& l : lines) s += l + "\n";
  return s;
}

// Text with line `line` (1-based) replaced.
std::string WithLine(const std::string& text, int line, const std::string& replacement) {
  std::vector<std::string> lines = Lines(text);
  lines.at(line - 1) = replacement;
  return Join(lines);
}

std::vector<std::string> Words(const std::string& line) {
  std::istringstream in(line);
  std::vector<std::string> w;
  std::string s;
  while (in >> s) w.push_back(s);
  return w;
}

std::string Unwords(const std::vector<std::string>& w) {
  std::string s;
  for (size_t i = 0; i < w.size(); ++i) s += (i ? " " : "") + w[i];
  return s;
}

void ExpectSameRecords(const CarmenLog& a, const CarmenLog& b) {
  ASSERT_EQ(a.lasers.size(), b.lasers.size());
  ASSERT_EQ(a.odom.size(), b.odom.size());
  for (size_t k = 0; k < a.lasers.size(); ++k) {
    const CarmenLaserRecord &x = a.lasers[k], &y = b.lasers[k];
    ASSERT_EQ(x.line, y.line);
    ASSERT_EQ(x.ranges, y.ranges) << k;
    ASSERT_EQ(x.laser_pose.x, y.laser_pose.x);
    ASSERT_EQ(x.laser_pose.y, y.laser_pose.y);
    ASSERT_EQ(x.laser_pose.yaw, y.laser_pose.yaw);
    ASSERT_EQ(x.odom_pose.x, y.odom_pose.x);
    ASSERT_EQ(x.odom_pose.yaw, y.odom_pose.yaw);
    ASSERT_EQ(x.ipc_timestamp, y.ipc_timestamp);
    ASSERT_EQ(x.logger_timestamp, y.logger_timestamp);
    ASSERT_EQ(x.stamp, y.stamp);
  }
  for (size_t k = 0; k < a.odom.size(); ++k) {
    const CarmenOdomRecord &x = a.odom[k], &y = b.odom[k];
    ASSERT_EQ(x.line, y.line);
    ASSERT_EQ(x.pose.x, y.pose.x);
    ASSERT_EQ(x.pose.y, y.pose.y);
    ASSERT_EQ(x.pose.yaw, y.pose.yaw);
    ASSERT_EQ(x.tv, y.tv);
    ASSERT_EQ(x.rv, y.rv);
    ASSERT_EQ(x.accel, y.accel);
    ASSERT_EQ(x.stamp, y.stamp);
  }
  EXPECT_EQ(a.params, b.params);
  EXPECT_EQ(a.skipped, b.skipped);
  EXPECT_EQ(a.comment_lines, b.comment_lines);
  EXPECT_EQ(a.lines, b.lines);
  EXPECT_EQ(a.stamps_repaired, b.stamps_repaired);
  EXPECT_EQ(a.no_return_m, b.no_return_m);
}

// ---------------------------------------------------------------------------------------------

struct Expected {
  std::string path;
  size_t scans, readings, odom;
  int params, comments;
  bool clock, corrected;
};

TEST(Carmen, RealLogsParseWithTheirCounts) {
  SKIP_WITHOUT_DATA();
  const Expected logs[] = {
      {Freiburg(), 2008, 360, 17691, 245, 5, false, true},
      {Intel(), 13631, 180, 26915, 2, 9, true, false},
      {Fr079(), 4934, 360, 8951, 187, 11, true, false},
      {MitCsail(), 1988, 361, 0, 0, 3, true, false},
  };
  for (const Expected& x : logs) {
    const auto t0 = std::chrono::steady_clock::now();
    const CarmenLog log = CarmenLog::Read(x.path);
    const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    std::printf("  %s: %.3f s\n", x.path.c_str(), s);
    EXPECT_LT(s, 5.0) << x.path;  // about 0.4 s for intel.clf.bz2 (bzip2 bound), generous here
    ASSERT_EQ(log.lasers.size(), x.scans) << x.path;
    for (const CarmenLaserRecord& r : log.lasers) ASSERT_EQ(r.ranges.size(), x.readings);
    EXPECT_EQ(log.odom.size(), x.odom) << x.path;
    EXPECT_EQ(log.param_lines, x.params) << x.path;
    EXPECT_EQ(log.comment_lines, x.comments) << x.path;
    EXPECT_EQ(log.has_clock, x.clock) << x.path;
    EXPECT_EQ(log.poses_corrected, x.corrected) << x.path;
    EXPECT_FLOAT_EQ(log.no_return_m, 81.825f) << x.path;  // all four are SICK LMS logs
    for (size_t k = 1; k < log.lasers.size(); ++k)
      ASSERT_GE(log.lasers[k].stamp, log.lasers[k - 1].stamp) << x.path << " scan " << k;
    for (size_t k = 1; k < log.odom.size(); ++k)
      ASSERT_GE(log.odom[k].stamp, log.odom[k - 1].stamp) << x.path << " odom " << k;
  }
  const CarmenLog freiburg = CarmenLog::Read(Freiburg());
  EXPECT_EQ(freiburg.lines, 21957);
  EXPECT_EQ(freiburg.skipped.at("NEFF"), 2008);  // GMapping's effective sample size
  EXPECT_EQ(freiburg.skipped.size(), 1u);
  EXPECT_EQ(freiburg.params.at("robot_front_laser_max"), "80.99");
  EXPECT_DOUBLE_EQ(freiburg.lasers[7].stamp, 7.0);  // no clock: the scan index
  // intel.clf: unpadded microseconds (3153 stamps) and one scan 0.70 s early.
  const CarmenLog intel = CarmenLog::Read(Intel());
  EXPECT_EQ(intel.stamps_repaired, 3153);
  EXPECT_EQ(intel.stamps_out_of_order, 1);
  EXPECT_TRUE(intel.skipped.empty());
  const CarmenLog fr079 = CarmenLog::Read(Fr079());
  EXPECT_EQ(fr079.stamps_repaired, 0);
  EXPECT_EQ(fr079.stamps_out_of_order, 0);
}

TEST(Carmen, IntelUnpaddedMicrosecondsAreRepaired) {
  SKIP_WITHOUT_DATA();
  // Lines 1075-1083 of intel.clf: 928.887240 ... 928.911500 are 928.088724 ... 928.091150
  // written unpadded, then 928.184885 follows.
  const CarmenLog log = CarmenLog::Parse(HeadOfBz2(Intel(), 1100), "intel-head.clf");
  const CarmenLaserRecord* at1077 = nullptr;
  for (const CarmenLaserRecord& r : log.lasers)
    if (r.line == 1077) at1077 = &r;
  ASSERT_NE(at1077, nullptr);
  EXPECT_DOUBLE_EQ(at1077->ipc_timestamp, 976052928.893090);
  EXPECT_NEAR(at1077->stamp, 976052928.089309, 1e-6);
}

TEST(Carmen, PlainGzipAndBzip2GiveTheSameRecords) {
  SKIP_WITHOUT_DATA();
  const std::string text = HeadOfBz2(Intel(), 400);
  ASSERT_EQ(Lines(text).size(), 400u);
  const CarmenLog ref = CarmenLog::Parse(text, "intel-head.clf");
  EXPECT_GT(ref.lasers.size(), 100u);
  EXPECT_GT(ref.odom.size(), 200u);
  EXPECT_GT(ref.stamps_repaired, 0);  // lines 28, 90, ... are in the first 400
  const std::string plain = TempPath("head.clf"), gz = TempPath("head.clf.gz"),
                    bz = TempPath("head.clf.bz2"), disguised = TempPath("head-gzip.clf"),
                    two = TempPath("head-two-streams.clf.bz2");
  WritePlain(plain, text);
  WriteGz(gz, text);
  WriteBz2(bz, text);
  WriteGz(disguised, text);  // gzip content under a plain name: the magic bytes decide
  // Two bzip2 streams back to back (as pbzip2 writes): the halves at a line boundary.
  const size_t half = text.find('\n', text.size() / 2) + 1;
  WritePlain(two, Bz2Bytes(text.substr(0, half)) + Bz2Bytes(text.substr(half)));
  for (const std::string& p : {plain, gz, bz, disguised, two}) {
    SCOPED_TRACE(p);
    const CarmenLog log = CarmenLog::Read(p);
    EXPECT_EQ(log.path, p);
    ExpectSameRecords(ref, log);
  }
  EXPECT_NE(ReadBytes(gz), text);
}

TEST(Carmen, SyntheticLogRoundTripsExactly) {
  SyntheticLog s;
  const CarmenLog log = CarmenLog::Parse(s.Text(), "synthetic.clf");
  ASSERT_EQ(log.lasers.size(), 6u);
  ASSERT_EQ(log.odom.size(), 6u);
  EXPECT_EQ(log.param_lines, 2);
  EXPECT_EQ(log.comment_lines, 2);
  EXPECT_EQ(log.params.at("robot_use_laser"), "on");
  EXPECT_FALSE(log.poses_corrected);
  EXPECT_TRUE(std::isinf(log.no_return_m));  // no SICK codes, no saturated value
  const CarmenLaserRecord& r = log.lasers[3];
  EXPECT_EQ(r.line, SyntheticLog::LineOfFlaser(3));
  ASSERT_EQ(r.ranges.size(), 8u);
  EXPECT_FLOAT_EQ(r.ranges[2], 1.53f);
  EXPECT_DOUBLE_EQ(r.laser_pose.x, 0.15);
  EXPECT_DOUBLE_EQ(r.laser_pose.yaw, 0.06);
  EXPECT_DOUBLE_EQ(r.ipc_timestamp, 1000.35);
  EXPECT_DOUBLE_EQ(r.logger_timestamp, 0.35);
  EXPECT_DOUBLE_EQ(r.stamp, 1000.35);
  const CarmenOdomRecord& o = log.odom[2];
  EXPECT_EQ(o.line, SyntheticLog::LineOfOdom(2));
  EXPECT_DOUBLE_EQ(o.pose.y, 0.02);
  EXPECT_DOUBLE_EQ(o.tv, 0.5);
  EXPECT_DOUBLE_EQ(o.rv, 0.1);
  EXPECT_DOUBLE_EQ(o.stamp, 1000.2);
  // Other messages are skipped and counted; CRLF line ends are accepted.
  std::string text = s.Text() + "RLASER 2 1.0 2.0 0 0 0 0 0 0 1.0 h 0\nSYNC tag 1.0 h 0\n\n";
  for (size_t i = text.find('\n'); i != std::string::npos; i = text.find('\n', i + 2))
    text.insert(i, "\r");
  const CarmenLog more = CarmenLog::Parse(text, "x.corrected.log");
  EXPECT_EQ(more.skipped.at("RLASER"), 1);
  EXPECT_EQ(more.skipped.at("SYNC"), 1);
  EXPECT_EQ(more.lasers.size(), 6u);
  EXPECT_TRUE(more.poses_corrected);  // by its name
  EXPECT_EQ(more.lines, 19);          // the empty line counts
}

TEST(Carmen, MalformedLinesAreRefusedWithTheirLineNumber) {
  SyntheticLog s;
  const std::string text = s.Text();
  const int f2 = SyntheticLog::LineOfFlaser(2), o4 = SyntheticLog::LineOfOdom(4);
  const std::string at_f2 = "line " + std::to_string(f2) + ":";
  const std::string at_o4 = "line " + std::to_string(o4) + ":";
  std::vector<std::string> w = Words(s.FlaserLine(2));
  auto with = [&](const std::vector<std::string>& words) {
    return WithLine(text, f2, Unwords(words));
  };
  auto expect = [&](const std::string& t, const std::string& where, const std::string& what) {
    const std::string msg = ParseError(t);
    EXPECT_NE(msg.find("synthetic.clf"), std::string::npos) << msg;
    EXPECT_NE(msg.find(where), std::string::npos) << msg;
    EXPECT_NE(msg.find(what), std::string::npos) << msg;
  };
  {  // fewer readings than num_readings promises
    std::vector<std::string> v(w.begin(), w.begin() + 6);
    expect(with(v), at_f2, "truncated FLASER");
  }
  {  // all readings, pose cut
    std::vector<std::string> v(w.begin(), w.begin() + 2 + 8 + 3);
    expect(with(v), at_f2, "missing pose");
  }
  {  // more fields than promised
    std::vector<std::string> v = w;
    v.insert(v.begin() + 3, "2.5");
    expect(with(v), at_f2, "wrong num_readings");
  }
  {  // non-numeric reading, pose and timestamp
    std::vector<std::string> v = w;
    v[4] = "1.2x";
    expect(with(v), at_f2, "reading 3 of 8 '1.2x' is not a number");
    v = w;
    v[2 + 8 + 1] = "abc";
    expect(with(v), at_f2, "FLASER y 'abc' is not a number");
    v = w;
    v[2 + 8 + 6] = "12:00";
    expect(with(v), at_f2, "ipc_timestamp '12:00' is not a number");
  }
  {  // non-finite numbers
    std::vector<std::string> v = w;
    v[3] = "nan";
    expect(with(v), at_f2, "not finite");
    v = w;
    v[2 + 8 + 2] = "inf";
    expect(with(v), at_f2, "not finite");
    v = w;
    v[5] = "1e60";  // beyond a float
    expect(with(v), at_f2, "out of range");
  }
  {  // bad num_readings
    std::vector<std::string> v = w;
    v[1] = "-8";
    expect(with(v), at_f2, "negative");
    v[1] = "9999999";
    expect(with(v), at_f2, "absurd");
    v[1] = "99999999999999999999999";
    expect(with(v), at_f2, "absurd");
    v[1] = "8.0";
    expect(with(v), at_f2, "not an integer");
    v[1] = "0";
    expect(with(v), at_f2, "num_readings is 0");
    expect(WithLine(text, f2, "FLASER"), at_f2, "without num_readings");
  }
  {  // ODOM
    std::vector<std::string> v = Words(s.OdomLine(4));
    v.pop_back();
    expect(WithLine(text, o4, Unwords(v)), at_o4, "truncated ODOM");
    v = Words(s.OdomLine(4));
    v[4] = "fast";
    expect(WithLine(text, o4, Unwords(v)), at_o4, "ODOM tv 'fast' is not a number");
  }
  // A line that is no CARMEN message at all; a PARAM without value.
  expect(WithLine(text, 3, "\x01\x02garbage"), "line 3:", "not a CARMEN message name");
  expect(WithLine(text, 4, "PARAM lonely"), "line 4:", "PARAM without a value");
}

TEST(Carmen, TimeGoingBackwardsIsRefusedWithTheLine) {
  SyntheticLog s;
  const std::string text = s.Text();
  {  // scan 4 stamped 50 s before scan 3
    const int line = SyntheticLog::LineOfFlaser(4);
    std::vector<std::string> w = Words(s.FlaserLine(4));
    w[2 + 8 + 6] = "950.000000";
    const std::string msg = ParseError(WithLine(text, line, Unwords(w)));
    EXPECT_NE(msg.find("line " + std::to_string(line) + ":"), std::string::npos) << msg;
    EXPECT_NE(msg.find("backwards"), std::string::npos) << msg;
    EXPECT_NE(msg.find("at line " + std::to_string(SyntheticLog::LineOfFlaser(3))),
              std::string::npos)
        << msg;
  }
  {  // ODOM record 2 before record 1
    const int line = SyntheticLog::LineOfOdom(2);
    std::vector<std::string> w = Words(s.OdomLine(2));
    w[7] = "990.0";
    const std::string msg = ParseError(WithLine(text, line, Unwords(w)));
    EXPECT_NE(msg.find("line " + std::to_string(line) + ":"), std::string::npos) << msg;
    EXPECT_NE(msg.find("ODOM timestamps go backwards"), std::string::npos) << msg;
  }
  {  // a step back under a second is tolerated, counted and clamped
    std::vector<std::string> w = Words(s.FlaserLine(4));
    w[2 + 8 + 6] = "1000.200000";  // scan 3 is at 1000.35
    const CarmenLog log =
        CarmenLog::Parse(WithLine(text, SyntheticLog::LineOfFlaser(4), Unwords(w)), "t.clf");
    EXPECT_EQ(log.stamps_out_of_order, 1);
    EXPECT_DOUBLE_EQ(log.lasers[4].ipc_timestamp, 1000.2);
    EXPECT_DOUBLE_EQ(log.lasers[4].stamp, 1000.35);
  }
  {  // unpadded microseconds: 1000.450000 stands for 1000.045 and is repaired, not refused
    SyntheticLog z;
    z.t0 = 999.9;  // FLASER stamps 999.95, 1000.05, 1000.15, ...
    std::vector<std::string> w = Words(z.FlaserLine(1));
    w[2 + 8 + 6] = "1000.450000";  // true 1000.045000, between 999.95 and 1000.15
    const CarmenLog log =
        CarmenLog::Parse(WithLine(z.Text(), SyntheticLog::LineOfFlaser(1), Unwords(w)), "t.clf");
    EXPECT_EQ(log.stamps_repaired, 1);
    EXPECT_NEAR(log.lasers[1].stamp, 1000.045, 1e-9);
    EXPECT_EQ(log.stamps_out_of_order, 0);
  }
}

TEST(Carmen, EmptyAndScanlessLogsAreRefused) {
  EXPECT_NE(ParseError("").find("empty log"), std::string::npos);
  EXPECT_NE(ParseError("\n\n").find("no FLASER"), std::string::npos);
  SyntheticLog s;
  std::string odom_only;
  for (int k = 0; k < 3; ++k) odom_only += s.OdomLine(k) + "\n";
  const std::string msg = ParseError("# header\n" + odom_only);
  EXPECT_NE(msg.find("no FLASER records"), std::string::npos) << msg;
  EXPECT_NE(msg.find("3 ODOM"), std::string::npos) << msg;
  const std::string empty = TempPath("empty.clf");
  WritePlain(empty, "");
  EXPECT_NE(IoErrorOf([&] { CarmenLog::Read(empty); }).find(empty), std::string::npos);
  const std::string empty_gz = TempPath("empty.clf.gz");
  WriteGz(empty_gz, "");
  EXPECT_NE(IoErrorOf([&] { CarmenLog::Read(empty_gz); }).find("empty log"), std::string::npos);
}

TEST(Carmen, MissingFilesAndCorruptStreamsAreRefused) {
  const std::string missing = "/nonexistent/gridloc/intel.clf.bz2";
  EXPECT_NE(IoErrorOf([&] { CarmenLog::Read(missing); }).find(missing), std::string::npos);
  EXPECT_NE(IoErrorOf([&] { OpenCarmenLog(missing); }).find(missing), std::string::npos);
  EXPECT_NE(IoErrorOf([] { CarmenLog::Read(::testing::TempDir()); }).find("folder"),
            std::string::npos);

  SyntheticLog s;
  s.scans = 400;
  s.readings = 60;
  const std::string text = s.Text();
  std::mt19937 rng(7);
  for (const char* kind : {"gz", "bz2"}) {
    const bool gz = std::string(kind) == "gz";
    const std::string good = TempPath(std::string("good.clf.") + kind);
    if (gz) {
      WriteGz(good, text);
    } else {
      WriteBz2(good, text);
    }
    ASSERT_EQ(CarmenLog::Read(good).lasers.size(), 400u);
    const std::string bytes = ReadBytes(good);
    {  // cut in half
      const std::string p = TempPath(std::string("truncated.clf.") + kind);
      WritePlain(p, bytes.substr(0, bytes.size() / 2));
      const std::string msg = IoErrorOf([&] { CarmenLog::Read(p); });
      EXPECT_NE(msg.find(p), std::string::npos) << msg;
      EXPECT_NE(msg.find("truncated"), std::string::npos) << msg;
    }
    for (int trial = 0; trial < 5; ++trial) {  // a few bytes overwritten in the middle
      std::string bad = bytes;
      std::uniform_int_distribution<size_t> at(bytes.size() / 4, 3 * bytes.size() / 4);
      for (int i = 0; i < 8; ++i) bad[at(rng)] ^= static_cast<char>(0x5a);
      const std::string p = TempPath(std::string("corrupt.clf.") + kind);
      WritePlain(p, bad);
      const std::string msg = IoErrorOf([&] { CarmenLog::Read(p); });
      EXPECT_NE(msg.find(p), std::string::npos) << msg;
      EXPECT_NE(msg.find(gz ? "gzip" : "bzip2"), std::string::npos) << msg;
    }
  }
}

// Seeded random logs: every truncated or garbled FLASER/ODOM line is refused at its line.
TEST(Carmen, RandomCorruptionsAreRefusedAtTheirLine) {
  for (uint32_t seed = 1; seed <= 40; ++seed) {
    std::mt19937 rng(seed);
    SyntheticLog s;
    s.scans = 3 + static_cast<int>(rng() % 10);
    s.readings = 1 + static_cast<int>(rng() % 50);
    const std::string text = s.Text();
    const int k = static_cast<int>(rng() % s.scans);
    const bool flaser = rng() % 2 == 0;
    const int line = flaser ? SyntheticLog::LineOfFlaser(k) : SyntheticLog::LineOfOdom(k);
    std::vector<std::string> w = Words(flaser ? s.FlaserLine(k) : s.OdomLine(k));
    const size_t host = w.size() - 2;  // ipc_hostname, free text
    if (rng() % 2 == 0) {
      w.resize(1 + rng() % (w.size() - 1));  // drop 1.. all-but-one fields
    } else {
      size_t i = 1 + rng() % (w.size() - 1);
      if (i == host) --i;
      w[i] = rng() % 2 == 0 ? "x" + w[i] : "nan";
    }
    const std::string msg = ParseError(WithLine(text, line, Unwords(w)));
    EXPECT_NE(msg.find("line " + std::to_string(line) + ":"), std::string::npos)
        << "seed " << seed << ": " << msg;
  }
}

TEST(Carmen, ReadScanKeepsOnlyValidReadingsInTheLaserFrame) {
  // Readings: 0, -1, 81.91 and 81.83 (SICK no-return codes) give no point; 81.82 is a return.
  std::string text =
      "FLASER 8 2.0 0.0 -1.0 81.91 3.5 81.83 81.82 4.0 1 2 0.5 1 2 0.5 10.000000 h 0.0\n";
  text += "FLASER 8 1 1 1 1 1 1 1 1 1 2 0.5 1 2 0.5 10.100000 h 0.1\n";
  auto ds = std::make_unique<CarmenDataset>(CarmenLog::Parse(text, "scan.clf"));
  EXPECT_EQ(ds->kind(), "carmen");
  EXPECT_FLOAT_EQ(ds->log().no_return_m, 81.825f);
  const Scan scan = ds->ReadScan(0);
  ASSERT_EQ(scan.points.size(), 4u);
  ASSERT_EQ(scan.ring, std::vector<uint16_t>(4, 0));
  EXPECT_DOUBLE_EQ(scan.stamp, 10.0);
  const double r[4] = {2.0, 3.5, 81.82, 4.0};
  const int beam[4] = {0, 4, 6, 7};
  for (int j = 0; j < 4; ++j) {
    const double a = -0.5 * kPi + beam[j] * kPi / 8;  // even n: 180/n deg steps from -90
    EXPECT_NEAR(scan.points[j].x, r[j] * std::cos(a), 1e-4) << j;
    EXPECT_NEAR(scan.points[j].y, r[j] * std::sin(a), 1e-4) << j;
    EXPECT_EQ(scan.points[j].z, 0.0f);
  }
  EXPECT_NEAR(scan.points[0].y, -2.0, 1e-6);  // beam 0 looks right (-y)
  // The beam formula: even n from -90 deg by 180/n, odd n both ends.
  EXPECT_DOUBLE_EQ(CarmenBeamAngle(0, 360), -0.5 * kPi);
  EXPECT_NEAR(CarmenBeamAngle(359, 360), 0.5 * kPi - kPi / 360, 1e-12);
  EXPECT_NEAR(CarmenBeamAngle(180, 361), 0.0, 1e-12);
  EXPECT_NEAR(CarmenBeamAngle(360, 361), 0.5 * kPi, 1e-12);
  EXPECT_NEAR(CarmenBeamAngle(90, 180), 0.0, 1e-12);
  EXPECT_THROW(ds->ReadScan(2), Error);
  EXPECT_THROW(ds->ReadScan(-1), Error);
}

TEST(Carmen, RealScansHaveOnePointPerValidReading) {
  SKIP_WITHOUT_DATA();
  for (const std::string& path : {Freiburg(), Intel(), MitCsail()}) {
    const auto ds = OpenCarmenLog(path);
    const auto& carmen = static_cast<const CarmenDataset&>(*ds);
    const float no_return = carmen.log().no_return_m;
    for (int k = 0; k < ds->size(); k += 97) {
      const CarmenLaserRecord& rec = carmen.log().lasers[k];
      size_t valid = 0;
      for (float v : rec.ranges) valid += v > 0.0f && v < no_return;
      const Scan scan = ds->ReadScan(k);
      ASSERT_EQ(scan.points.size(), valid) << path << " scan " << k;
      ASSERT_EQ(scan.ring.size(), valid);
      EXPECT_DOUBLE_EQ(scan.stamp, ds->stamp(k));
      for (const PointXYZI& p : scan.points) {
        const float r = std::hypot(p.x, p.y);
        ASSERT_GT(r, 0.0f);
        ASSERT_LT(r, no_return);
        ASSERT_EQ(p.z, 0.0f);
      }
    }
  }
}

TEST(Carmen, FreiburgPosesAreTrustedAndIndoorLogsHaveNone) {
  SKIP_WITHOUT_DATA();
  const auto freiburg = OpenCarmenLog(Freiburg());
  ASSERT_TRUE(freiburg->has_poses());
  EXPECT_EQ(freiburg->size(), 2008);
  const auto& fc = static_cast<const CarmenDataset&>(*freiburg);
  for (int k : {0, 100, 1500, 2007}) {
    const Pose2 p = fc.laser_pose(k);
    const Eigen::Isometry3d T = freiburg->T_map_sensor(k);
    EXPECT_NEAR(T.translation().x(), p.x, 1e-12);
    EXPECT_NEAR(T.translation().y(), p.y, 1e-12);
    EXPECT_EQ(T.translation().z(), 0.0);
    EXPECT_NEAR(std::atan2(T.linear()(1, 0), T.linear()(0, 0)), std::remainder(p.yaw, 2 * kPi),
                1e-9);
    EXPECT_NEAR(T.linear()(2, 2), 1.0, 1e-12);
  }
  // 1.75 km route: the corrected laser poses add up to about that.
  double length = 0.0;
  for (int k = 1; k < freiburg->size(); ++k)
    length += std::hypot(fc.laser_pose(k).x - fc.laser_pose(k - 1).x,
                         fc.laser_pose(k).y - fc.laser_pose(k - 1).y);
  EXPECT_GT(length, 1600.0);
  EXPECT_LT(length, 1900.0);
  EXPECT_TRUE(freiburg->odometry().empty());  // its ODOM lines are re-anchored, clockless
  EXPECT_TRUE(freiburg->imu().empty());
  for (int k = 1; k < freiburg->size(); ++k) ASSERT_GT(freiburg->stamp(k), freiburg->stamp(k - 1));

  const auto intel = OpenCarmenLog(Intel());
  EXPECT_FALSE(intel->has_poses());
  try {
    intel->T_map_sensor(0);
    ADD_FAILURE() << "intel has no trusted poses";
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ErrorCode::kInvalidInput);
  }
  const auto& ic = static_cast<const CarmenDataset&>(*intel);
  EXPECT_DOUBLE_EQ(ic.laser_pose(5).x, ic.log().lasers[5].laser_pose.x);
  // Wheel odometry from its ODOM lines: one sample each, distance non-decreasing, ~509 m.
  const auto& odo = intel->odometry();
  ASSERT_EQ(odo.size(), 26915u);
  EXPECT_EQ(odo.front().distance_m, 0.0);
  for (size_t i = 1; i < odo.size(); ++i) {
    ASSERT_GE(odo[i].distance_m, odo[i - 1].distance_m);
    ASSERT_GE(odo[i].stamp, odo[i - 1].stamp);
  }
  EXPECT_NEAR(odo.back().distance_m, 509.1, 1.0);
  EXPECT_DOUBLE_EQ(odo[100].speed_mps, ic.log().odom[100].tv);
  EXPECT_TRUE(intel->imu().empty());
  EXPECT_TRUE(intel->gps().empty());
  const auto mit = OpenCarmenLog(MitCsail());
  EXPECT_FALSE(mit->has_poses());
  EXPECT_TRUE(mit->odometry().empty());  // FLASER only
}

TEST(Carmen, DefaultWeightingMarksEveryPointVerticalAndLosesNone) {
  SKIP_WITHOUT_DATA();
  const Engine engine = testing::MakeEngine("cpu");
  for (const std::string& path : {Freiburg(), Intel(), MitCsail()}) {
    const auto ds = OpenCarmenLog(path);
    const WeightingOptions o = ds->DefaultWeighting();
    EXPECT_TRUE(o.all_points_vertical);
    EXPECT_FALSE(o.ring_compression);
    EXPECT_FALSE(o.vertical_surfaces);
    EXPECT_EQ(o.beams.size(), 1);
    EXPECT_LT(o.max_range, 81.83f);
    EXPECT_GT(o.max_range, 81.82f);
    for (int k = 0; k < ds->size(); k += ds->size() / 7) {
      const Scan scan = ds->ReadScan(k);
      if (scan.points.empty()) continue;
      const WeightedCloud cloud = engine.WeightPoints(scan, o);
      const int64_t n = static_cast<int64_t>(scan.points.size());
      EXPECT_EQ(cloud.stats.input_points, n) << path << " " << k;
      EXPECT_EQ(cloud.stats.weighted_points, n) << path << " " << k;
      EXPECT_EQ(cloud.stats.vertical_features, n) << path << " " << k;
      EXPECT_EQ(cloud.stats.collisions, 0) << path << " " << k;
      EXPECT_EQ(cloud.stats.out_of_range, 0) << path << " " << k;
      EXPECT_EQ(cloud.stats.unassigned, 0) << path << " " << k;
      ASSERT_EQ(static_cast<int64_t>(cloud.points.size()), n);
      for (const WeightedPoint& p : cloud.points) ASSERT_FLOAT_EQ(p.w, o.vertical_weight);
    }
  }
  // The same through every backend available here (OpenCL on PoCL or a GPU where present).
  const auto ds = OpenCarmenLog(Freiburg());
  const Scan scan = ds->ReadScan(1000);
  for (const std::string& kind : testing::BackendKinds()) {
    const WeightedCloud cloud =
        testing::MakeEngine(kind).WeightPoints(scan, ds->DefaultWeighting());
    EXPECT_EQ(cloud.stats.weighted_points, static_cast<int64_t>(scan.points.size())) << kind;
    EXPECT_EQ(cloud.stats.collisions, 0) << kind;
  }
}

// The beam-angle formula agrees with the corrected Freiburg poses better than the alternatives:
// mean nearest-neighbour distance (under 1 m) between scans 1-5 apart that turned > 15 deg.
TEST(Carmen, BeamAngleFormulaFitsTheCorrectedFreiburgPosesBest) {
  SKIP_WITHOUT_DATA();
  const auto ds = OpenCarmenLog(Freiburg());
  const auto& fc = static_cast<const CarmenDataset&>(*ds);
  const float no_return = fc.log().no_return_m;
  auto score = [&](const std::function<double(int, int)>& angle) {
    const int n = static_cast<int>(fc.log().lasers[0].ranges.size());
    std::vector<std::vector<Eigen::Vector2d>> world(ds->size());
    for (int k = 0; k < ds->size(); ++k) {
      const CarmenLaserRecord& r = fc.log().lasers[k];
      for (int i = 0; i < n; ++i) {
        const double v = r.ranges[i];
        if (!(v > 0.0 && v < no_return)) continue;
        const double a = r.laser_pose.yaw + angle(i, n);
        world[k].emplace_back(r.laser_pose.x + v * std::cos(a), r.laser_pose.y + v * std::sin(a));
      }
    }
    double sum = 0.0;
    int64_t count = 0;
    for (int k = 0; k < ds->size(); ++k) {
      for (int j = k + 1; j < std::min(ds->size(), k + 6); ++j) {
        const Pose2 a = fc.laser_pose(k), b = fc.laser_pose(j);
        if (std::fabs(std::remainder(b.yaw - a.yaw, 2 * kPi)) < 15.0 * kPi / 180 ||
            std::hypot(b.x - a.x, b.y - a.y) > 8.0)
          continue;
        for (const Eigen::Vector2d& q : world[j]) {
          double best = 1.0;
          for (const Eigen::Vector2d& p : world[k]) best = std::min(best, (p - q).squaredNorm());
          if (best < 1.0) {
            sum += std::sqrt(best);
            ++count;
          }
        }
      }
    }
    return sum / static_cast<double>(count);
  };
  const double chosen = score(CarmenBeamAngle);
  const double ends = score([](int i, int n) { return -0.5 * kPi + i * kPi / (n - 1); });
  const double centred = score([](int i, int n) { return -0.5 * kPi + (i + 0.5) * kPi / n; });
  std::printf("  mean NN distance: -90+i*180/n %.4f m, -90+i*180/(n-1) %.4f m, centred %.4f m\n",
              chosen, ends, centred);
  EXPECT_LT(chosen, ends);
  EXPECT_LT(chosen, centred);
}

TEST(Carmen, RecognisesLogNames) {
  for (const char* p : {"a.log", "b.clf", "x/y/fr079.clf.bz2", "F.LOG.GZ", "c.log.bz2"})
    EXPECT_TRUE(IsCarmenLogPath(p)) << p;
  for (const char* p : {"a.txt", "kitti/00", "a.clf.zip", "log", "a.gz", "a.bz2", "a.logx"})
    EXPECT_FALSE(IsCarmenLogPath(p)) << p;
}

}  // namespace
}  // namespace gridloc
