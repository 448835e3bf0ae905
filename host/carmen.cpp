// Reader of CARMEN 2D laser logs: streaming input (plain, zlib gz*, libbz2 BZ2_bzRead), the line
// parser for FLASER / ODOM / PARAM, the timestamp repair and checks, and CarmenDataset.
#include "gridloc/carmen.hpp"

#include <bzlib.h>
#include <sys/stat.h>
#include <zlib.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <charconv>
#include <climits>
#include <cmath>
#include <cstddef>
#include <cstdio>
#include <cstring>
#include <limits>
#include <string_view>

#include "gridloc/error.hpp"

namespace gridloc {
namespace {

constexpr double kPi = 3.14159265358979323846;
// SICK LMS range codes 8183..8191 cm (no echo, dazzle, ...): readings from 81.83 m on.
constexpr float kSickFirstCode = 81.83f;
constexpr float kSickNoReturn = 81.825f;  // half a centimetre below, clear of float rounding
constexpr size_t kMaxLineBytes = size_t{64} << 20;

[[noreturn]] void Fail(const std::string& path, const std::string& what) {
  throw Error(ErrorCode::kIo, "carmen: " + path + ": " + what);
}

[[noreturn]] void FailLine(const std::string& path, int line, const std::string& what) {
  throw Error(ErrorCode::kIo, "carmen: " + path + " line " + std::to_string(line) + ": " + what);
}

std::string Quote(std::string_view s) {
  std::string out = "'";
  for (char c : s.substr(0, 40)) out += std::isprint(static_cast<unsigned char>(c)) ? c : '?';
  return out + (s.size() > 40 ? "...'" : "'");
}

// ---------------------------------------------------------------------------------------------
// Byte sources: the decompressed bytes of a log, read in chunks.

class Source {
 public:
  virtual ~Source() = default;
  // Up to n bytes into buf; 0 at the end. Throws Error(kIo) for a read error or corrupt data.
  virtual size_t Read(char* buf, size_t n) = 0;
};

class StringSource : public Source {
 public:
  explicit StringSource(const std::string& text) : text_(text) {}
  size_t Read(char* buf, size_t n) override {
    const size_t got = std::min(n, text_.size() - pos_);
    std::memcpy(buf, text_.data() + pos_, got);
    pos_ += got;
    return got;
  }

 private:
  const std::string& text_;
  size_t pos_ = 0;
};

class PlainSource : public Source {
 public:
  PlainSource(FILE* f, std::string path) : f_(f), path_(std::move(path)) {}
  ~PlainSource() override { std::fclose(f_); }
  size_t Read(char* buf, size_t n) override {
    const size_t got = std::fread(buf, 1, n, f_);
    if (got == 0 && std::ferror(f_))
      Fail(path_, std::string("read error: ") + std::strerror(errno));
    return got;
  }

 private:
  FILE* f_;
  std::string path_;
};

class GzSource : public Source {
 public:
  explicit GzSource(std::string path) : path_(std::move(path)) {
    gz_ = gzopen(path_.c_str(), "rb");
    if (gz_ == nullptr) Fail(path_, std::string("cannot open: ") + std::strerror(errno));
    gzbuffer(gz_, 1 << 17);
  }
  ~GzSource() override { gzclose(gz_); }
  size_t Read(char* buf, size_t n) override {
    const int got = gzread(gz_, buf, static_cast<unsigned>(std::min<size_t>(n, INT_MAX)));
    int err = Z_OK;
    const char* msg = gzerror(gz_, &err);
    if (got < 0 || err != Z_OK) {
      // Z_BUF_ERROR: the input ended inside the stream.
      Fail(path_, std::string(err == Z_BUF_ERROR ? "truncated" : "corrupt") +
                      " gzip stream (zlib: " + (msg != nullptr ? msg : "?") + ")");
    }
    return static_cast<size_t>(got);
  }

 private:
  std::string path_;
  gzFile gz_ = nullptr;
};

class Bz2Source : public Source {
 public:
  Bz2Source(FILE* f, std::string path) : f_(f), path_(std::move(path)) { Open(nullptr, 0); }
  ~Bz2Source() override {
    int e = BZ_OK;
    if (bz_ != nullptr) BZ2_bzReadClose(&e, bz_);
    std::fclose(f_);
  }
  size_t Read(char* buf, size_t n) override {
    while (!done_) {
      int e = BZ_OK;
      const int got = BZ2_bzRead(&e, bz_, buf, static_cast<int>(std::min<size_t>(n, 1 << 30)));
      if (e == BZ_OK) {
        if (got > 0) return static_cast<size_t>(got);
        continue;
      }
      if (e != BZ_STREAM_END) Fail(path_, Describe(e));
      // End of one bzip2 stream: a file may hold several in a row (pbzip2, cat a.bz2 b.bz2).
      void* unused = nullptr;
      int num_unused = 0;
      int e2 = BZ_OK;
      BZ2_bzReadGetUnused(&e2, bz_, &unused, &num_unused);
      const std::string rest(static_cast<const char*>(unused), num_unused > 0 ? num_unused : 0);
      BZ2_bzReadClose(&e2, bz_);
      bz_ = nullptr;
      if (rest.empty()) {
        const int c = std::fgetc(f_);
        if (c == EOF) {
          done_ = true;
        } else {
          std::ungetc(c, f_);
        }
      }
      if (!done_) {
        Open(rest.data(), static_cast<int>(rest.size()));
        ++stream_;
      }
      if (got > 0) return static_cast<size_t>(got);
    }
    return 0;
  }

 private:
  void Open(const char* unused, int num_unused) {
    int e = BZ_OK;
    bz_ = BZ2_bzReadOpen(&e, f_, 0, 0, const_cast<char*>(unused), num_unused);
    if (e != BZ_OK) {
      if (bz_ != nullptr) BZ2_bzReadClose(&e, bz_);
      bz_ = nullptr;
      Fail(path_, "cannot start bzip2 decompression (libbz2 error " + std::to_string(e) + ")");
    }
  }
  std::string Describe(int e) const {
    switch (e) {
      case BZ_UNEXPECTED_EOF:
        return "truncated bzip2 stream (the file ends inside it)";
      case BZ_DATA_ERROR:
        return "corrupt bzip2 stream (data or CRC error)";
      case BZ_DATA_ERROR_MAGIC:
        return stream_ > 0 ? "trailing data after the bzip2 stream is not bzip2"
                           : "not a bzip2 stream";
      case BZ_IO_ERROR:
        return std::string("read error: ") + std::strerror(errno);
      case BZ_MEM_ERROR:
        return "out of memory decompressing bzip2";
      default:
        return "bzip2 error " + std::to_string(e);
    }
  }

  FILE* f_;
  std::string path_;
  BZFILE* bz_ = nullptr;
  bool done_ = false;
  int stream_ = 0;
};

// Opens `path` and picks the decoder by its first bytes: 1f 8b gzip, "BZh1".."BZh9" bzip2, else
// plain text.
std::unique_ptr<Source> OpenSource(const std::string& path) {
  struct stat st;
  if (stat(path.c_str(), &st) != 0) Fail(path, std::string("cannot open: ") + std::strerror(errno));
  if (S_ISDIR(st.st_mode)) Fail(path, "is a folder, not a log file");
  FILE* f = std::fopen(path.c_str(), "rb");
  if (f == nullptr) Fail(path, std::string("cannot open: ") + std::strerror(errno));
  unsigned char magic[4] = {0, 0, 0, 0};
  const size_t got = std::fread(magic, 1, 4, f);
  if (std::ferror(f)) {
    const std::string why = std::strerror(errno);
    std::fclose(f);
    Fail(path, "read error: " + why);
  }
  std::rewind(f);
  if (got >= 2 && magic[0] == 0x1f && magic[1] == 0x8b) {
    std::fclose(f);
    return std::make_unique<GzSource>(path);
  }
  if (got >= 4 && magic[0] == 'B' && magic[1] == 'Z' && magic[2] == 'h' && magic[3] >= '1' &&
      magic[3] <= '9')
    return std::make_unique<Bz2Source>(f, path);
  return std::make_unique<PlainSource>(f, path);
}

// Splits a source into lines (without '\n' and a trailing '\r').
class LineReader {
 public:
  LineReader(std::unique_ptr<Source> src, std::string path)
      : src_(std::move(src)), path_(std::move(path)), buf_(size_t{1} << 20) {}

  bool Next(std::string_view* line) {
    for (;;) {
      const char* nl =
          static_cast<const char*>(std::memchr(buf_.data() + begin_, '\n', end_ - begin_));
      if (nl != nullptr || (eof_ && begin_ < end_)) {
        const size_t stop = nl != nullptr ? static_cast<size_t>(nl - buf_.data()) : end_;
        size_t len = stop - begin_;
        if (len > 0 && buf_[begin_ + len - 1] == '\r') --len;
        *line = std::string_view(buf_.data() + begin_, len);
        begin_ = nl != nullptr ? stop + 1 : end_;
        return true;
      }
      if (eof_) return false;
      // Keep the partial line, then refill behind it.
      if (begin_ > 0) {
        std::memmove(buf_.data(), buf_.data() + begin_, end_ - begin_);
        end_ -= begin_;
        begin_ = 0;
      }
      if (end_ == buf_.size()) {
        if (buf_.size() >= kMaxLineBytes)
          Fail(path_, "a line longer than " + std::to_string(kMaxLineBytes >> 20) +
                          " MiB: not a CARMEN log");
        buf_.resize(buf_.size() * 2);
      }
      const size_t got = src_->Read(buf_.data() + end_, buf_.size() - end_);
      if (got == 0) eof_ = true;
      end_ += got;
    }
  }

 private:
  std::unique_ptr<Source> src_;
  std::string path_;
  std::vector<char> buf_;
  size_t begin_ = 0, end_ = 0;
  bool eof_ = false;
};

// ---------------------------------------------------------------------------------------------
// The line parser.

bool IsSpace(char c) { return c == ' ' || c == '\t' || c == '\v' || c == '\f'; }

void Split(std::string_view line, std::vector<std::string_view>* tok) {
  tok->clear();
  size_t i = 0;
  const size_t n = line.size();
  while (i < n) {
    while (i < n && IsSpace(line[i])) ++i;
    const size_t b = i;
    while (i < n && !IsSpace(line[i])) ++i;
    if (i > b) tok->push_back(line.substr(b, i - b));
  }
}

// CARMEN message names: upper-case letters, digits, '_' and '-', starting with a letter.
bool IsMessageName(std::string_view s) {
  if (s.empty() || s[0] < 'A' || s[0] > 'Z') return false;
  for (char c : s)
    if (!((c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '_' || c == '-')) return false;
  return true;
}

// Whether a timestamp was written as digits '.' six digits (the microsecond format).
bool IsSixDecimals(std::string_view s) {
  const size_t dot = s.find('.');
  if (dot == std::string_view::npos || dot == 0 || s.size() - dot - 1 != 6) return false;
  for (size_t i = 0; i < s.size(); ++i)
    if (i != dot && !std::isdigit(static_cast<unsigned char>(s[i]))) return false;
  return true;
}

class Parser {
 public:
  Parser(CarmenLog* log, std::string path) : log_(log), path_(std::move(path)) {}

  void Line(std::string_view line) {
    ++line_;
    Split(line, &tok_);
    if (tok_.empty()) return;
    if (tok_[0][0] == '#') {
      ++log_->comment_lines;
      return;
    }
    const std::string_view name = tok_[0];
    if (name == "FLASER") {
      Flaser();
    } else if (name == "ODOM") {
      Odom();
    } else if (name == "PARAM") {
      if (tok_.size() < 3) FailLine(path_, line_, "PARAM without a value");
      log_->params[std::string(tok_[1])] = std::string(tok_[2]);
      ++log_->param_lines;
    } else if (IsMessageName(name)) {
      ++log_->skipped[std::string(name)];
    } else {
      FailLine(path_, line_,
               Quote(name) + " is not a CARMEN message name (FLASER, ODOM, PARAM, ...)");
    }
  }

  int line() const { return line_; }
  std::vector<uint8_t> laser_six, odom_six;  // per record: ipc_timestamp had six decimals

 private:
  // Field i as a finite number; `what` names it in the message (built only on failure).
  double Number(size_t i, const char* what) const {
    std::string_view s = tok_[i];
    if (s.size() > 1 && s[0] == '+') s.remove_prefix(1);
    double v = 0.0;
    const auto r = std::from_chars(s.data(), s.data() + s.size(), v);
    if (r.ec == std::errc() && r.ptr == s.data() + s.size() && std::isfinite(v)) return v;
    BadNumber(i, std::string(tok_[0]) + " " + what, r.ec, r.ptr == s.data() + s.size());
  }

  [[noreturn]] void BadNumber(size_t i, const std::string& what, std::errc ec, bool whole) const {
    const std::string field = what + " " + Quote(tok_[i]);
    if (ec == std::errc::result_out_of_range) FailLine(path_, line_, field + " is out of range");
    if (ec != std::errc() || !whole) FailLine(path_, line_, field + " is not a number");
    FailLine(path_, line_, field + " is not finite");
  }

  Pose2 Pose(size_t i, const char* x, const char* y, const char* theta) const {
    Pose2 p;
    p.x = Number(i, x);
    p.y = Number(i + 1, y);
    p.yaw = Number(i + 2, theta);
    return p;
  }

  void Flaser() {
    if (tok_.size() < 2) FailLine(path_, line_, "FLASER without num_readings");
    const std::string_view ns = tok_[1];
    long long n = 0;
    const auto r = std::from_chars(ns.data(), ns.data() + ns.size(), n);
    if (r.ec == std::errc::result_out_of_range)
      FailLine(path_, line_, "FLASER num_readings " + Quote(ns) + " is absurd");
    if (r.ec != std::errc() || r.ptr != ns.data() + ns.size())
      FailLine(path_, line_, "FLASER num_readings " + Quote(ns) + " is not an integer");
    if (n < 0) FailLine(path_, line_, "FLASER num_readings " + std::string(ns) + " is negative");
    if (n == 0) FailLine(path_, line_, "FLASER num_readings is 0 (a scan without readings)");
    if (n > CarmenLog::kMaxReadings)
      FailLine(path_, line_,
               "FLASER num_readings " + std::string(ns) + " is absurd (more than " +
                   std::to_string(CarmenLog::kMaxReadings) + ")");
    const size_t readings = static_cast<size_t>(n);
    const size_t after = tok_.size() - 2;  // fields after num_readings
    if (after < readings)
      FailLine(path_, line_,
               "truncated FLASER: num_readings is " + std::to_string(n) + " but only " +
                   std::to_string(after) +
                   " fields follow (the readings, then x y theta odom_x odom_y odom_theta "
                   "ipc_timestamp ipc_hostname logger_timestamp)");
    if (after < readings + 9)
      FailLine(path_, line_,
               "truncated FLASER: after the " + std::to_string(n) + " readings only " +
                   std::to_string(after - readings) +
                   " of the 9 fields x y theta odom_x odom_y odom_theta ipc_timestamp "
                   "ipc_hostname logger_timestamp (missing pose or timestamps)");
    if (after > readings + 9)
      FailLine(path_, line_,
               "FLASER has " + std::to_string(after - readings - 9) +
                   " field(s) more than num_readings = " + std::to_string(n) +
                   " promises (readings, 6 pose numbers, ipc_timestamp ipc_hostname "
                   "logger_timestamp): wrong num_readings?");
    CarmenLaserRecord rec;
    rec.line = line_;
    rec.ranges.resize(readings);
    for (size_t i = 0; i < readings; ++i) {
      std::string_view s = tok_[2 + i];
      if (s.size() > 1 && s[0] == '+') s.remove_prefix(1);
      float v = 0.0f;
      const auto rr = std::from_chars(s.data(), s.data() + s.size(), v);
      if (rr.ec != std::errc() || rr.ptr != s.data() + s.size() || !std::isfinite(v))
        BadNumber(2 + i, "FLASER reading " + std::to_string(i + 1) + " of " + std::to_string(n),
                  rr.ec, rr.ptr == s.data() + s.size());
      rec.ranges[i] = v;
    }
    const size_t p = 2 + readings;
    rec.laser_pose = Pose(p, "x", "y", "theta");
    rec.odom_pose = Pose(p + 3, "odom_x", "odom_y", "odom_theta");
    rec.ipc_timestamp = Number(p + 6, "ipc_timestamp");
    rec.logger_timestamp = Number(p + 8, "logger_timestamp");
    laser_six.push_back(IsSixDecimals(tok_[p + 6]) ? 1 : 0);
    log_->lasers.push_back(std::move(rec));
  }

  void Odom() {
    if (tok_.size() != 10)
      FailLine(path_, line_,
               std::string(tok_.size() < 10 ? "truncated ODOM" : "ODOM with extra fields") +
                   ": expected the 9 fields x y theta tv rv accel ipc_timestamp ipc_hostname "
                   "logger_timestamp, found " +
                   std::to_string(tok_.size() - 1));
    CarmenOdomRecord rec;
    rec.line = line_;
    rec.pose = Pose(1, "x", "y", "theta");
    rec.tv = Number(4, "tv");
    rec.rv = Number(5, "rv");
    rec.accel = Number(6, "accel");
    rec.ipc_timestamp = Number(7, "ipc_timestamp");
    rec.logger_timestamp = Number(9, "logger_timestamp");
    odom_six.push_back(IsSixDecimals(tok_[7]) ? 1 : 0);
    log_->odom.push_back(rec);
  }

  CarmenLog* log_;
  std::string path_;
  int line_ = 0;
  std::vector<std::string_view> tok_;
};

// ---------------------------------------------------------------------------------------------
// Timestamps.

// Readings of a six-decimal stamp as one written with unpadded microseconds and reformatted:
// dropping m = 1, 2, ... of the trailing zeros of its decimals (577.994310 -> 577.099431),
// largest first. Unpadded microseconds never start with 0, so decimals .0xxxxx have none.
std::vector<double> UnpaddedReadings(double t) {
  std::vector<double> out;
  if (!(t > 0.0)) return out;
  const double sec = std::floor(t);
  long long usec = std::llround((t - sec) * 1e6);
  if (usec < 100000 || usec >= 1000000) return out;
  while (usec % 10 == 0) {
    usec /= 10;
    out.push_back(sec + static_cast<double>(usec) * 1e-6);
  }
  return out;
}

// Repairs, checks and clamps the stamps of one message type (see CarmenLog). Where stamp i+1
// is earlier than stamp i, records i, i-1, ... are re-read with unpadded microseconds, each
// taking its largest reading not after its successor (fewest zeros dropped: a 5-digit
// microsecond count is ten times likelier than a 4-digit one), until a record that is already
// in order as written. The repair is kept only when every record of that run has such a
// reading; otherwise the stamps stay as written and the check below tolerates or refuses the
// step. (Wrong stamps lie only in the first 0.1 s of a second, so a run cannot swallow a
// regular clock: it would need a reading for a stamp with decimals .0xxxxx.)
template <typename Record>
void FixStamps(const std::string& path, const char* type, const std::vector<uint8_t>& six,
               std::vector<Record>* recs, CarmenLog* log) {
  constexpr size_t kMaxRun = 100;
  const size_t n = recs->size();
  if (n == 0) return;
  std::vector<double> v(n);
  for (size_t i = 0; i < n; ++i) v[i] = (*recs)[i].ipc_timestamp;
  std::vector<double> fixed;  // fixed[q] replaces v[i - q]
  for (size_t i = n - 1; i-- > 0;) {
    if (!(v[i] > v[i + 1])) continue;
    double hi = v[i + 1];
    fixed.clear();
    bool ok = true;
    size_t r = i + 1;  // the run is [r, i]
    while (ok && r > 0 && v[r - 1] > hi) {
      ok = false;
      if (fixed.size() == kMaxRun || !six[r - 1]) break;
      for (double c : UnpaddedReadings(v[r - 1])) {
        if (c <= hi) {
          fixed.push_back(hi = c);
          ok = true;
          break;
        }
      }
      if (ok) --r;
    }
    if (!ok) continue;
    for (size_t q = 0; q < fixed.size(); ++q) v[i - q] = fixed[q];
    log->stamps_repaired += static_cast<int>(fixed.size());
    i = r;  // go on before the run
  }
  double latest = v[0];
  size_t latest_i = 0;
  (*recs)[0].stamp = v[0];
  for (size_t i = 1; i < n; ++i) {
    if (v[i] < latest) {
      const double back = latest - v[i];
      if (back > CarmenLog::kMaxBackwardStep) {
        char msg[256];
        std::snprintf(msg, sizeof(msg),
                      "%s timestamps go backwards: ipc_timestamp %.6f is %.6f s earlier than "
                      "%.6f at line %d (more than the %.1f s tolerated)",
                      type, (*recs)[i].ipc_timestamp, back, latest, (*recs)[latest_i].line,
                      CarmenLog::kMaxBackwardStep);
        FailLine(path, (*recs)[i].line, msg);
      }
      ++log->stamps_out_of_order;
      v[i] = latest;
    } else {
      latest = v[i];
      latest_i = i;
    }
    (*recs)[i].stamp = v[i];
  }
}

std::string Lower(std::string s) {
  for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

bool EndsWith(const std::string& s, const std::string& end) {
  return s.size() >= end.size() && s.compare(s.size() - end.size(), end.size(), end) == 0;
}

CarmenLog ParseLines(LineReader* reader, const std::string& path) {
  CarmenLog log;
  log.path = path;
  Parser parser(&log, path);
  std::string_view line;
  while (reader->Next(&line)) parser.Line(line);
  log.lines = parser.line();

  if (log.lasers.empty()) {
    if (log.lines == 0) Fail(path, "empty log");
    std::string seen = std::to_string(log.odom.size()) + " ODOM, " +
                       std::to_string(log.param_lines) + " PARAM, " +
                       std::to_string(log.comment_lines) + " comment lines";
    for (const auto& [name, count] : log.skipped) seen += ", " + std::to_string(count) + " " + name;
    Fail(path, "no FLASER records in " + std::to_string(log.lines) + " lines (" + seen + ")");
  }

  log.has_clock = std::any_of(log.lasers.begin(), log.lasers.end(),
                              [](const CarmenLaserRecord& r) { return r.ipc_timestamp != 0.0; });
  if (log.has_clock) {
    FixStamps(path, "FLASER", parser.laser_six, &log.lasers, &log);
    FixStamps(path, "ODOM", parser.odom_six, &log.odom, &log);
  } else {
    for (size_t k = 0; k < log.lasers.size(); ++k) log.lasers[k].stamp = static_cast<double>(k);
    for (CarmenOdomRecord& r : log.odom) r.stamp = 0.0;
  }

  const size_t slash = path.find_last_of('/');
  const std::string base = Lower(slash == std::string::npos ? path : path.substr(slash + 1));
  log.poses_corrected =
      base.find("corrected") != std::string::npos || log.skipped.count("NEFF") > 0;

  float max_reading = -std::numeric_limits<float>::infinity();
  size_t total = 0;
  for (const CarmenLaserRecord& r : log.lasers) {
    for (float v : r.ranges) max_reading = std::max(max_reading, v);
    total += r.ranges.size();
  }
  if (max_reading >= kSickFirstCode) {
    log.no_return_m = kSickNoReturn;
  } else {
    size_t at_max = 0;
    for (const CarmenLaserRecord& r : log.lasers)
      at_max += static_cast<size_t>(std::count(r.ranges.begin(), r.ranges.end(), max_reading));
    log.no_return_m = max_reading > 0.0f && at_max >= 100 && at_max * 100 >= total
                          ? max_reading
                          : std::numeric_limits<float>::infinity();
  }
  return log;
}

}  // namespace

CarmenLog CarmenLog::Read(const std::string& path) {
  LineReader reader(OpenSource(path), path);
  return ParseLines(&reader, path);
}

CarmenLog CarmenLog::Parse(const std::string& text, const std::string& name) {
  LineReader reader(std::make_unique<StringSource>(text), name);
  return ParseLines(&reader, name);
}

double CarmenBeamAngle(int i, int n) {
  const int steps = n % 2 == 0 ? n : n - 1;
  return -0.5 * kPi + (steps > 0 ? i * kPi / steps : 0.0);
}

bool IsCarmenLogPath(const std::string& path) {
  std::string s = Lower(path);
  if (EndsWith(s, ".gz")) {
    s.resize(s.size() - 3);
  } else if (EndsWith(s, ".bz2")) {
    s.resize(s.size() - 4);
  }
  return EndsWith(s, ".log") || EndsWith(s, ".clf");
}

// ---------------------------------------------------------------------------------------------
// CarmenDataset.

CarmenDataset::CarmenDataset(CarmenLog log) : log_(std::move(log)) {
  if (log_.lasers.empty())
    throw Error(ErrorCode::kInvalidInput, "carmen: " + log_.path + " has no FLASER scans");
  for (const CarmenLaserRecord& r : log_.lasers) {
    for (float v : r.ranges) max_reading_ = std::max(max_reading_, v);
    max_readings_ = std::max(max_readings_, static_cast<int>(r.ranges.size()));
    auto& dirs = directions_[static_cast<int>(r.ranges.size())];
    if (dirs.empty()) {
      const int n = static_cast<int>(r.ranges.size());
      for (int i = 0; i < n; ++i) {
        const double a = CarmenBeamAngle(i, n);
        dirs.emplace_back(static_cast<float>(std::cos(a)), static_cast<float>(std::sin(a)));
      }
    }
  }
  if (log_.has_clock && !log_.poses_corrected) {
    double distance = 0.0;
    for (size_t i = 0; i < log_.odom.size(); ++i) {
      const CarmenOdomRecord& o = log_.odom[i];
      if (i > 0)
        distance +=
            std::hypot(o.pose.x - log_.odom[i - 1].pose.x, o.pose.y - log_.odom[i - 1].pose.y);
      odometry_.push_back(OdometrySample{o.stamp, distance, o.tv});
    }
  }
}

const CarmenLaserRecord& CarmenDataset::Record(int k) const {
  if (k < 0 || k >= size())
    throw Error(ErrorCode::kInvalidArgument, "carmen: scan " + std::to_string(k) +
                                                 " out of range (the log has " +
                                                 std::to_string(size()) + ")");
  return log_.lasers[k];
}

double CarmenDataset::stamp(int k) const { return Record(k).stamp; }

Pose2 CarmenDataset::laser_pose(int k) const { return Record(k).laser_pose; }

Scan CarmenDataset::ReadScan(int k) const {
  const CarmenLaserRecord& r = Record(k);
  const auto& dirs = directions_.at(static_cast<int>(r.ranges.size()));
  Scan scan;
  scan.stamp = r.stamp;
  scan.points.reserve(r.ranges.size());
  for (size_t i = 0; i < r.ranges.size(); ++i) {
    const float v = r.ranges[i];
    if (!(v > 0.0f) || !(v < log_.no_return_m)) continue;
    PointXYZI p;
    p.x = v * dirs[i].first;
    p.y = v * dirs[i].second;
    scan.points.push_back(p);
  }
  scan.ring.assign(scan.points.size(), 0);
  return scan;
}

Eigen::Isometry3d CarmenDataset::T_map_sensor(int k) const {
  const CarmenLaserRecord& r = Record(k);
  if (!log_.poses_corrected)
    throw Error(ErrorCode::kInvalidInput,
                "carmen: " + log_.path +
                    " has no trusted poses (its FLASER poses are odometry, not SLAM-corrected); "
                    "laser_pose(k) gives them in the odometry frame");
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::AngleAxisd(r.laser_pose.yaw, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  T.translation() = Eigen::Vector3d(r.laser_pose.x, r.laser_pose.y, 0.0);
  return T;
}

WeightingOptions CarmenDataset::DefaultWeighting() const {
  WeightingOptions o;
  o.beams = BeamTable::Planar();
  o.ring_source = RingSource::kRingField;  // ReadScan fills ring = 0
  o.ring_compression = false;              // one beam: no rings to compare
  o.vertical_surfaces = false;             // no normals from one horizontal line
  o.all_points_vertical = true;            // a horizontal 2D scan is Rohde's projection already
  o.min_range = 0.1f;
  o.max_range = std::isfinite(log_.no_return_m) ? std::min(log_.no_return_m, 10000.0f)
                                                : std::min(max_reading_ + 1.0f, 10000.0f);
  // Four columns per beam step over 360 deg: neighbouring beams never share a column.
  const int steps = max_readings_ % 2 == 0 ? max_readings_ : std::max(1, max_readings_ - 1);
  o.azimuth_bins = std::clamp(8 * steps, 8, 1 << 16);
  return o;
}

std::unique_ptr<Dataset> OpenCarmenLog(const std::string& path) {
  return std::make_unique<CarmenDataset>(CarmenLog::Read(path));
}

}  // namespace gridloc
