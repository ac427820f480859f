// HDF5 reading and writing of demonstration datasets, with the HDF5 C API.
#include "flowmatch/dataset.h"

#include <hdf5.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <stdexcept>

#include "common/atomic_file.h"

namespace symflow::fm {
namespace {

constexpr int kFormatVersion = 1;
// Largest observation or action dataset read (values; 4 GiB as float32): above, a file is
// refused before anything is allocated. Keeps every row count within int.
constexpr int64_t kMaxDatasetValues = int64_t(1) << 30;
constexpr const char* kFormatName = "symflow-demos";

// Closes an HDF5 identifier with the right function when it goes out of scope.
class H5Handle {
 public:
  using Closer = herr_t (*)(hid_t);
  H5Handle() = default;
  H5Handle(hid_t id, Closer closer) : id_(id), closer_(closer) {}
  H5Handle(const H5Handle&) = delete;
  H5Handle& operator=(const H5Handle&) = delete;
  H5Handle(H5Handle&& o) noexcept : id_(o.id_), closer_(o.closer_) { o.id_ = -1; }
  H5Handle& operator=(H5Handle&& o) noexcept {
    if (this != &o) {
      reset();
      id_ = o.id_;
      closer_ = o.closer_;
      o.id_ = -1;
    }
    return *this;
  }
  ~H5Handle() { reset(); }
  void reset() {
    if (id_ >= 0 && closer_) closer_(id_);
    id_ = -1;
  }
  hid_t get() const { return id_; }
  bool ok() const { return id_ >= 0; }

 private:
  hid_t id_ = -1;
  Closer closer_ = nullptr;
};

// Silences HDF5's own error stack printing while alive; errors become exceptions here.
class QuietH5Errors {
 public:
  QuietH5Errors() {
    H5Eget_auto2(H5E_DEFAULT, &func_, &data_);
    H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
  }
  ~QuietH5Errors() { H5Eset_auto2(H5E_DEFAULT, func_, data_); }

 private:
  H5E_auto2_t func_ = nullptr;
  void* data_ = nullptr;
};

[[noreturn]] void fail(const std::string& file, const std::string& field, const std::string& why) {
  throw std::runtime_error(file + ": " + field + ": " + why);
}

// The first non-finite element of a (rows x cols) row-major matrix as "element (t, i) is not
// finite (nan)", or "" when every element is finite. One check for the loader and validate().
std::string non_finite_message(const std::vector<float>& v, int cols,
                               const std::vector<std::string>& names) {
  for (size_t k = 0; k < v.size(); ++k) {
    if (std::isfinite(v[k])) continue;
    const size_t col = k % size_t(cols);
    std::string where = std::to_string(k / size_t(cols)) + ", " + std::to_string(col);
    if (col < names.size()) where += " '" + names[col] + "'";
    return "element (" + where + ") is not finite (" + (std::isnan(v[k]) ? "nan" : "inf") + ")";
  }
  return "";
}

H5Handle check(hid_t id, H5Handle::Closer closer, const std::string& file, const std::string& field,
               const char* what) {
  if (id < 0) fail(file, field, what);
  return H5Handle(id, closer);
}

H5Handle vlen_string_type() {
  hid_t t = H5Tcopy(H5T_C_S1);
  H5Tset_size(t, H5T_VARIABLE);
  H5Tset_cset(t, H5T_CSET_UTF8);
  return H5Handle(t, H5Tclose);
}

// ---- writing ----------------------------------------------------------------------------------

// Object creation properties without the creation and modification times HDF5 stores by
// default, so that the same demonstrations give the same bytes (a sweep over ranks compares
// files).
H5Handle untimed(hid_t plist_class) {
  H5Handle p(H5Pcreate(plist_class), H5Pclose);
  H5Pset_obj_track_times(p.get(), 0);
  return p;
}

struct Writer {
  std::string file;
  H5Handle dcpl = untimed(H5P_DATASET_CREATE), gcpl = untimed(H5P_GROUP_CREATE);

  void attr_strings(hid_t loc, const char* name, const std::vector<std::string>& v, bool scalar) {
    H5Handle type = vlen_string_type();
    hsize_t n = v.size();
    H5Handle space = scalar ? H5Handle(H5Screate(H5S_SCALAR), H5Sclose)
                            : H5Handle(H5Screate_simple(1, &n, nullptr), H5Sclose);
    H5Handle a = check(H5Acreate2(loc, name, type.get(), space.get(), H5P_DEFAULT, H5P_DEFAULT),
                       H5Aclose, file, name, "cannot create attribute");
    std::vector<const char*> ptrs;
    for (const auto& s : v) ptrs.push_back(s.c_str());
    if (H5Awrite(a.get(), type.get(), ptrs.data()) < 0) fail(file, name, "cannot write attribute");
  }
  void attr_string(hid_t loc, const char* name, const std::string& s) {
    attr_strings(loc, name, {s}, true);
  }
  template <class T>
  void attr_array(hid_t loc, const char* name, hid_t file_type, hid_t mem_type,
                  const std::vector<T>& v, bool scalar) {
    hsize_t n = v.size();
    H5Handle space = scalar ? H5Handle(H5Screate(H5S_SCALAR), H5Sclose)
                            : H5Handle(H5Screate_simple(1, &n, nullptr), H5Sclose);
    H5Handle a = check(H5Acreate2(loc, name, file_type, space.get(), H5P_DEFAULT, H5P_DEFAULT),
                       H5Aclose, file, name, "cannot create attribute");
    if (H5Awrite(a.get(), mem_type, v.data()) < 0) fail(file, name, "cannot write attribute");
  }
  void matrix(hid_t loc, const char* name, const std::vector<float>& v, int rows, int cols) {
    hsize_t dims[2] = {hsize_t(rows), hsize_t(cols)};
    H5Handle space(H5Screate_simple(2, dims, nullptr), H5Sclose);
    H5Handle d = check(
        H5Dcreate2(loc, name, H5T_IEEE_F32LE, space.get(), H5P_DEFAULT, dcpl.get(), H5P_DEFAULT),
        H5Dclose, file, name, "cannot create dataset");
    if (H5Dwrite(d.get(), H5T_NATIVE_FLOAT, H5S_ALL, H5S_ALL, H5P_DEFAULT, v.data()) < 0)
      fail(file, name, "cannot write dataset");
  }
  void signed_perm(hid_t loc, const std::string& prefix, const eq::SignedPerm& p) {
    std::vector<int32_t> perm(p.perm.begin(), p.perm.end());
    std::vector<int8_t> sign(p.sign.begin(), p.sign.end());
    attr_array(loc, (prefix + "_perm").c_str(), H5T_STD_I32LE, H5T_NATIVE_INT32, perm, false);
    attr_array(loc, (prefix + "_sign").c_str(), H5T_STD_I8LE, H5T_NATIVE_INT8, sign, false);
  }
};

// ---- reading ----------------------------------------------------------------------------------

struct Reader {
  std::string file;

  H5Handle open_attr(hid_t loc, const std::string& field, const char* name) {
    htri_t e = H5Aexists(loc, name);
    if (e <= 0) fail(file, field, "attribute is missing");
    return check(H5Aopen(loc, name, H5P_DEFAULT), H5Aclose, file, field, "cannot open attribute");
  }
  // Number of elements of an attribute's dataspace (1 for a scalar); rank must be 0 or 1.
  hsize_t attr_count(hid_t attr, const std::string& field) {
    H5Handle space(H5Aget_space(attr), H5Sclose);
    int rank = H5Sget_simple_extent_ndims(space.get());
    if (rank < 0 || rank > 1)
      fail(file, field, "expected a scalar or 1-D attribute, got rank " + std::to_string(rank));
    if (H5Sget_simple_extent_type(space.get()) == H5S_NULL)
      fail(file, field, "has no value (a null dataspace)");
    hssize_t n = H5Sget_simple_extent_npoints(space.get());
    return n < 0 ? 0 : hsize_t(n);
  }

  std::vector<std::string> strings(hid_t loc, const std::string& where, const char* name) {
    std::string field = where + name;
    H5Handle a = open_attr(loc, field, name);
    H5Handle ftype(H5Aget_type(a.get()), H5Tclose);
    if (H5Tget_class(ftype.get()) != H5T_STRING) fail(file, field, "expected a string attribute");
    hsize_t n = attr_count(a.get(), field);
    std::vector<std::string> out;
    if (H5Tis_variable_str(ftype.get()) > 0) {
      H5Handle mtype = vlen_string_type();
      std::vector<char*> ptrs(n, nullptr);
      if (H5Aread(a.get(), mtype.get(), ptrs.data()) < 0) fail(file, field, "cannot read");
      for (char* p : ptrs) out.emplace_back(p ? p : "");
      H5Handle space(H5Aget_space(a.get()), H5Sclose);
      H5Dvlen_reclaim(mtype.get(), space.get(), H5P_DEFAULT, ptrs.data());
    } else {
      size_t size = H5Tget_size(ftype.get());
      H5Handle mtype(H5Tcopy(H5T_C_S1), H5Tclose);
      H5Tset_size(mtype.get(), size);
      std::vector<char> buf(n * size + 1, '\0');
      if (H5Aread(a.get(), mtype.get(), buf.data()) < 0) fail(file, field, "cannot read");
      for (hsize_t i = 0; i < n; ++i) {
        const char* s = buf.data() + i * size;
        out.emplace_back(s, strnlen(s, size));
      }
    }
    return out;
  }
  std::string string(hid_t loc, const std::string& where, const char* name) {
    auto v = strings(loc, where, name);
    if (v.size() != 1)
      fail(file, where + name, "expected one string, got " + std::to_string(v.size()));
    return v[0];
  }
  // An integer attribute (any integer width in the file), converted to int64.
  std::vector<int64_t> ints(hid_t loc, const std::string& where, const char* name) {
    std::string field = where + name;
    H5Handle a = open_attr(loc, field, name);
    H5Handle ftype(H5Aget_type(a.get()), H5Tclose);
    if (H5Tget_class(ftype.get()) != H5T_INTEGER)
      fail(file, field, "expected an integer attribute");
    hsize_t n = attr_count(a.get(), field);
    std::vector<int64_t> out(n);
    if (H5Aread(a.get(), H5T_NATIVE_INT64, out.data()) < 0) fail(file, field, "cannot read");
    return out;
  }
  uint64_t uint64_scalar(hid_t loc, const std::string& where, const char* name) {
    std::string field = where + name;
    H5Handle a = open_attr(loc, field, name);
    H5Handle ftype(H5Aget_type(a.get()), H5Tclose);
    if (H5Tget_class(ftype.get()) != H5T_INTEGER)
      fail(file, field, "expected an integer attribute");
    if (attr_count(a.get(), field) != 1) fail(file, field, "expected a scalar");
    uint64_t v = 0;
    if (H5Aread(a.get(), H5T_NATIVE_UINT64, &v) < 0) fail(file, field, "cannot read");
    return v;
  }
  int64_t int_scalar(hid_t loc, const std::string& where, const char* name) {
    auto v = ints(loc, where, name);
    if (v.size() != 1) fail(file, where + name, "expected a scalar");
    return v[0];
  }
  eq::SignedPerm signed_perm(hid_t loc, const std::string& prefix, int n) {
    auto perm = ints(loc, "/", (prefix + "_perm").c_str());
    auto sign = ints(loc, "/", (prefix + "_sign").c_str());
    if (int(perm.size()) != n)
      fail(file, "/" + prefix + "_perm",
           "has " + std::to_string(perm.size()) + " entries, expected " + std::to_string(n));
    if (int(sign.size()) != n)
      fail(file, "/" + prefix + "_sign",
           "has " + std::to_string(sign.size()) + " entries, expected " + std::to_string(n));
    eq::SignedPerm p;
    for (int i = 0; i < n; ++i) {
      // Range first: int(4294967297) would be a valid index 1.
      p.perm.push_back(perm[i] >= 0 && perm[i] < n ? int(perm[i]) : -1);  // validate() reports -1
      p.sign.push_back(int8_t(sign[i]));
      if (sign[i] != 1 && sign[i] != -1) p.sign.back() = 0;  // validate() reports it
    }
    const std::string field = "/" + prefix + "_perm, /" + prefix + "_sign";
    for (int i = 0; i < n; ++i)
      if (p.perm[i] < 0)
        fail(file, field,
             "entry " + std::to_string(i) + " has source index " + std::to_string(perm[i]) +
                 ", not a permutation of 0.." + std::to_string(n - 1));
    try {
      p.validate(field);
    } catch (const std::invalid_argument& e) {
      throw std::runtime_error(file + ": " + e.what());
    }
    // g_r is a reflection: applied twice it is the identity (every method relies on it).
    if (const std::string defect = p.involution_defect(); !defect.empty())
      fail(file, field, "is not an involution (g_r " + defect + ")");
    return p;
  }
  // A (T x cols) float dataset; `names` name the columns in error messages.
  std::vector<float> matrix(hid_t loc, const std::string& field, const char* name,
                            const std::vector<std::string>& names, int* rows_out) {
    const int cols = int(names.size());
    htri_t e = H5Lexists(loc, name, H5P_DEFAULT);
    if (e <= 0) fail(file, field, "dataset is missing");
    H5Handle d =
        check(H5Dopen2(loc, name, H5P_DEFAULT), H5Dclose, file, field, "cannot open dataset");
    H5Handle ftype(H5Dget_type(d.get()), H5Tclose);
    if (H5Tget_class(ftype.get()) != H5T_FLOAT) fail(file, field, "expected a float dataset");
    H5Handle space(H5Dget_space(d.get()), H5Sclose);
    int rank = H5Sget_simple_extent_ndims(space.get());
    if (rank != 2) fail(file, field, "expected a 2-D dataset, got rank " + std::to_string(rank));
    hsize_t dims[2];
    H5Sget_simple_extent_dims(space.get(), dims, nullptr);
    if (dims[1] != hsize_t(cols))
      fail(file, field,
           "has shape (" + std::to_string(dims[0]) + ", " + std::to_string(dims[1]) +
               "), expected (T, " + std::to_string(cols) + ")");
    // Before allocating: the extent must be plausible and, unless the data are compressed,
    // stored in the file (a chunked dataset can declare 2^44 rows that were never written).
    if (dims[0] > hsize_t(kMaxDatasetValues) / std::max<hsize_t>(dims[1], 1))
      fail(file, field,
           "has shape (" + std::to_string(dims[0]) + ", " + std::to_string(dims[1]) +
               "): more than " + std::to_string(kMaxDatasetValues) + " values");
    const hsize_t needed = dims[0] * dims[1] * H5Tget_size(ftype.get());
    H5Handle dcpl(H5Dget_create_plist(d.get()), H5Pclose);
    const bool filtered = dcpl.ok() && H5Pget_nfilters(dcpl.get()) > 0;
    const hsize_t stored = H5Dget_storage_size(d.get());
    if (!filtered && stored < needed)
      fail(file, field,
           "has shape (" + std::to_string(dims[0]) + ", " + std::to_string(dims[1]) +
               ") but stores only " + std::to_string(stored) + " of its " + std::to_string(needed) +
               " bytes (never written?)");
    std::vector<float> v(dims[0] * dims[1]);
    if (!v.empty() &&
        H5Dread(d.get(), H5T_NATIVE_FLOAT, H5S_ALL, H5S_ALL, H5P_DEFAULT, v.data()) < 0)
      fail(file, field, "cannot read dataset");
    const std::string non_finite = non_finite_message(v, cols, names);
    if (!non_finite.empty()) fail(file, field, non_finite);
    *rows_out = int(dims[0]);
    return v;
  }
};

}  // namespace

int64_t DemoDataset::total_steps() const {
  int64_t n = 0;
  for (const auto& e : episodes) n += e.length;
  return n;
}

double DemoDataset::success_rate() const {
  if (episodes.empty()) return 0.0;
  int s = 0;
  for (const auto& e : episodes) s += e.success ? 1 : 0;
  return double(s) / double(episodes.size());
}

void DemoDataset::validate(const std::string& what) const {
  auto bad = [&](const std::string& field, const std::string& why) {
    throw std::invalid_argument(what + ": " + field + ": " + why);
  };
  if (obs_names.empty()) bad("obs_names", "no observation dimensions");
  if (act_names.empty()) bad("act_names", "no action dimensions");
  if (obs_reflection.size() != obs_dim())
    bad("obs_reflection", "has size " + std::to_string(obs_reflection.size()) + ", expected " +
                              std::to_string(obs_dim()));
  if (act_reflection.size() != act_dim())
    bad("act_reflection", "has size " + std::to_string(act_reflection.size()) + ", expected " +
                              std::to_string(act_dim()));
  obs_reflection.validate(what + ": obs_reflection");
  act_reflection.validate(what + ": act_reflection");
  for (size_t i = 0; i < episodes.size(); ++i) {
    const Episode& e = episodes[i];
    std::string f = "episode " + std::to_string(i) + " (seed " + std::to_string(e.seed) + ", " +
                    sims::config_name(e.config) + ")";
    if (e.length < 1) bad(f, "is empty");
    if (e.obs.size() != size_t(e.length) * obs_dim())
      bad(f + " obs", "has " + std::to_string(e.obs.size()) + " values, expected " +
                          std::to_string(e.length) + " x " + std::to_string(obs_dim()));
    if (e.actions.size() != size_t(e.length) * act_dim())
      bad(f + " actions", "has " + std::to_string(e.actions.size()) + " values, expected " +
                              std::to_string(e.length) + " x " + std::to_string(act_dim()));
    // The same test the file loader applies: a NaN or Inf would only surface later as a
    // diverged loss or NaN normaliser statistics.
    const std::string bad_obs = non_finite_message(e.obs, obs_dim(), obs_names);
    if (!bad_obs.empty()) bad(f + " obs", bad_obs);
    const std::string bad_act = non_finite_message(e.actions, act_dim(), act_names);
    if (!bad_act.empty()) bad(f + " actions", bad_act);
  }
}

void write_dataset(const DemoDataset& ds, const std::string& path) {
  ds.validate(path);
  QuietH5Errors quiet;
  AtomicFile out(path);  // a failed write leaves no half-written file behind
  Writer w{path};
  {
    H5Handle f = check(H5Fcreate(out.tmp().c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT),
                       H5Fclose, path, "/", "cannot create the file (is the folder writable?)");
    hid_t root = f.get();
    w.attr_string(root, "format", kFormatName);
    w.attr_array<int32_t>(root, "format_version", H5T_STD_I32LE, H5T_NATIVE_INT32, {kFormatVersion},
                          true);
    w.attr_string(root, "task", ds.task);
    w.attr_string(root, "variant", ds.variant);
    w.attr_strings(root, "obs_names", ds.obs_names, false);
    w.attr_strings(root, "act_names", ds.act_names, false);
    w.signed_perm(root, "obs", ds.obs_reflection);
    w.signed_perm(root, "act", ds.act_reflection);

    H5Handle data = check(H5Gcreate2(root, "data", H5P_DEFAULT, w.gcpl.get(), H5P_DEFAULT), H5Gclose,
                          path, "/data", "cannot create group");
    w.attr_array<int64_t>(data.get(), "num_demos", H5T_STD_I64LE, H5T_NATIVE_INT64,
                          {int64_t(ds.episodes.size())}, true);
    w.attr_array<int64_t>(data.get(), "total", H5T_STD_I64LE, H5T_NATIVE_INT64, {ds.total_steps()},
                          true);
    for (size_t i = 0; i < ds.episodes.size(); ++i) {
      const Episode& e = ds.episodes[i];
      std::string name = "demo_" + std::to_string(i);
      H5Handle g =
          check(H5Gcreate2(data.get(), name.c_str(), H5P_DEFAULT, w.gcpl.get(), H5P_DEFAULT),
                H5Gclose, path, "/data/" + name, "cannot create group");
      w.matrix(g.get(), "obs", e.obs, e.length, ds.obs_dim());
      w.matrix(g.get(), "actions", e.actions, e.length, ds.act_dim());
      w.attr_array<int64_t>(g.get(), "num_samples", H5T_STD_I64LE, H5T_NATIVE_INT64,
                            {int64_t(e.length)}, true);
      w.attr_array<uint64_t>(g.get(), "seed", H5T_STD_U64LE, H5T_NATIVE_UINT64, {e.seed}, true);
      w.attr_string(g.get(), "config", sims::config_name(e.config));
      w.attr_array<uint8_t>(g.get(), "success", H5T_STD_U8LE, H5T_NATIVE_UINT8,
                            {uint8_t(e.success ? 1 : 0)}, true);
    }
    if (H5Fflush(root, H5F_SCOPE_GLOBAL) < 0) fail(path, "/", "cannot flush the file");
  }
  out.commit();
}

DemoDataset load_dataset(const std::string& path) {
  QuietH5Errors quiet;
  if (!std::filesystem::exists(path)) fail(path, "/", "file does not exist");
  if (H5Fis_hdf5(path.c_str()) <= 0) fail(path, "/", "not an HDF5 file");
  H5Handle f = check(H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT), H5Fclose, path, "/",
                     "cannot open the file");
  Reader r{path};
  hid_t root = f.get();
  DemoDataset ds;
  std::string format = r.string(root, "/", "format");
  if (format != kFormatName)
    fail(path, "/format", "is '" + format + "', expected '" + kFormatName + "'");
  int64_t version = r.int_scalar(root, "/", "format_version");
  if (version != kFormatVersion)
    fail(path, "/format_version",
         "is " + std::to_string(version) + ", this build reads " + std::to_string(kFormatVersion));
  ds.task = r.string(root, "/", "task");
  ds.variant = r.string(root, "/", "variant");
  ds.obs_names = r.strings(root, "/", "obs_names");
  ds.act_names = r.strings(root, "/", "act_names");
  if (ds.obs_names.empty()) fail(path, "/obs_names", "is empty");
  if (ds.act_names.empty()) fail(path, "/act_names", "is empty");
  ds.obs_reflection = r.signed_perm(root, "obs", ds.obs_dim());
  ds.act_reflection = r.signed_perm(root, "act", ds.act_dim());

  if (H5Lexists(root, "data", H5P_DEFAULT) <= 0) fail(path, "/data", "group is missing");
  H5Handle data =
      check(H5Gopen2(root, "data", H5P_DEFAULT), H5Gclose, path, "/data", "cannot open group");
  int64_t n = r.int_scalar(data.get(), "/data/", "num_demos");
  if (n < 0) fail(path, "/data/num_demos", "is negative");
  int64_t total = r.int_scalar(data.get(), "/data/", "total");
  for (int64_t i = 0; i < n; ++i) {
    std::string name = "demo_" + std::to_string(i);
    std::string where = "/data/" + name;
    if (H5Lexists(data.get(), name.c_str(), H5P_DEFAULT) <= 0)
      fail(path, where, "group is missing (num_demos = " + std::to_string(n) + ")");
    H5Handle g = check(H5Gopen2(data.get(), name.c_str(), H5P_DEFAULT), H5Gclose, path, where,
                       "cannot open group");
    Episode e;
    int rows_obs = 0, rows_act = 0;
    e.obs = r.matrix(g.get(), where + "/obs", "obs", ds.obs_names, &rows_obs);
    e.actions = r.matrix(g.get(), where + "/actions", "actions", ds.act_names, &rows_act);
    if (rows_obs != rows_act)
      fail(path, where + "/actions",
           "has " + std::to_string(rows_act) + " rows but obs has " + std::to_string(rows_obs));
    if (rows_obs < 1) fail(path, where + "/obs", "is empty");
    e.length = rows_obs;
    int64_t ns = r.int_scalar(g.get(), where + "/", "num_samples");
    if (ns != e.length)
      fail(path, where + "/num_samples",
           "is " + std::to_string(ns) + " but the datasets have " + std::to_string(e.length) +
               " rows");
    e.seed = r.uint64_scalar(g.get(), where + "/", "seed");
    std::string cfg = r.string(g.get(), where + "/", "config");
    try {
      e.config = sims::parse_config(cfg);
    } catch (const std::invalid_argument& ex) {
      fail(path, where + "/config", ex.what());
    }
    int64_t s = r.int_scalar(g.get(), where + "/", "success");
    if (s != 0 && s != 1) fail(path, where + "/success", "is " + std::to_string(s) + ", not 0/1");
    e.success = s == 1;
    ds.episodes.push_back(std::move(e));
  }
  if (total != ds.total_steps())
    fail(path, "/data/total",
         "is " + std::to_string(total) + " but the episodes hold " +
             std::to_string(ds.total_steps()) + " steps");
  return ds;
}

}  // namespace symflow::fm
