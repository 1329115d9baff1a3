// The biped in Pinocchio, checked against biped-model's q'' and timed (see run.sh).
//
//   biped STATES.txt
//
// STATES.txt comes from `cargo run --release -p biped-model --example pinocchio_reference`:
// one state per line, q[7] qd[7] M[4] F[4] and biped-model's qdd[7] (SI units; the order of
// biped_model::idx: x0, y0, alpha, betaL, betaR, gammaL, gammaR).
//
// The model: point masses only (zero rotational inertia), a planar root joint (x, y and a
// rotation about z) carrying the torso mass at its origin, and per leg a revolute hip r0
// below the torso mass and a revolute knee l1 below the hip, with the thigh mass r1 below
// the hip and the shank mass r2 below the knee; gravity -g along y. biped-model measures
// alpha and gamma clockwise, Pinocchio's rotations about z are counter-clockwise, so the
// Pinocchio coordinates are theta = -alpha, beta, -gamma; the planar joint's velocity is
// in the torso frame, so x0'' and y0'' come from a = R (dv + w x v).
//
// Prints the largest relative difference between Pinocchio's q'' (double and float, both
// routes) and ours, then, per route and scalar type, ns per forward dynamics: the best of
// 200 rounds over all states (the minimum is the figure least disturbed by other load on
// the machine; the Rust side times itself the same way). Exits 1 if Pinocchio's double
// q'' and ours differ by more than 1e-4 relative (ours is f32).

#include <pinocchio/algorithm/aba.hpp>
#include <pinocchio/algorithm/cholesky.hpp>
#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/algorithm/kinematics.hpp>
#include <pinocchio/algorithm/rnea.hpp>
#include <pinocchio/multibody.hpp>

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <limits>
#include <sstream>
#include <string>
#include <vector>

namespace pin = pinocchio;

// Params::RABBIT.
constexpr double M0 = 12.0, M1 = 6.8, M2 = 3.2;
constexpr double R0 = 0.2, R1 = 0.163, R2 = 0.128, L1 = 0.4, L2 = 0.4, G = 9.81;

struct Case {
  std::array<double, 7> q, qd, qdd_ours;
  std::array<double, 4> torque, force;
};

template <typename S> struct Biped {
  using Model = pin::ModelTpl<S>;
  using Data = pin::DataTpl<S>;
  using V3 = Eigen::Matrix<S, 3, 1>;
  using M3 = Eigen::Matrix<S, 3, 3>;
  using SE3 = pin::SE3Tpl<S>;
  using Inertia = pin::InertiaTpl<S>;
  using VecX = typename Model::VectorXs;

  Model model;
  pin::JointIndex shank_l = 0, shank_r = 0;

  Biped() {
    auto point = [](double m, double below) {
      return Inertia(S(m), V3(S(0), S(-below), S(0)), M3::Zero());
    };
    auto offset = [](double below) {
      return SE3(M3::Identity(), V3(S(0), S(-below), S(0)));
    };
    auto root = model.addJoint(0, pin::JointModelPlanarTpl<S>(), SE3::Identity(), "root");
    model.appendBodyToJoint(root, point(M0, 0.0), SE3::Identity());
    for (int leg = 0; leg < 2; ++leg) {
      auto hip = model.addJoint(root, pin::JointModelRevoluteTpl<S, 0, 2>(), offset(R0), leg ? "hip_r" : "hip_l");
      model.appendBodyToJoint(hip, point(M1, R1), SE3::Identity());
      auto knee = model.addJoint(hip, pin::JointModelRevoluteTpl<S, 0, 2>(), offset(L1), leg ? "knee_r" : "knee_l");
      model.appendBodyToJoint(knee, point(M2, R2), SE3::Identity());
      (leg ? shank_r : shank_l) = knee;
    }
    model.gravity.linear(V3(S(0), S(-G), S(0)));
  }

  // Pinocchio's q, v, tau of a case: root (x, y, cos theta, sin theta), then hip_l, knee_l,
  // hip_r, knee_r.
  VecX q_of(const Case &c) const {
    VecX q(model.nq);
    q << S(c.q[0]), S(c.q[1]), S(std::cos(-c.q[2])), S(std::sin(-c.q[2])), S(c.q[3]),
        S(-c.q[5]), S(c.q[4]), S(-c.q[6]);
    return q;
  }
  VecX v_of(const Case &c) const {
    // World velocity of the torso mass into the torso frame: R(theta)^T (x0', y0').
    const double th = -c.q[2], ct = std::cos(th), st = std::sin(th);
    VecX v(model.nv);
    v << S(ct * c.qd[0] + st * c.qd[1]), S(-st * c.qd[0] + ct * c.qd[1]), S(-c.qd[2]), S(c.qd[3]),
        S(-c.qd[5]), S(c.qd[4]), S(-c.qd[6]);
    return v;
  }
  VecX tau_of(const Case &c) const {
    VecX tau(model.nv);
    tau << S(0), S(0), S(0), S(c.torque[0]), S(-c.torque[2]), S(c.torque[1]), S(-c.torque[3]);
    return tau;
  }
  // The foot forces as Pinocchio's external forces: on each shank's joint, in its frame.
  std::vector<pin::ForceTpl<S>> fext_of(Data &data, const Case &c) const {
    pin::forwardKinematics(model, data, q_of(c));
    std::vector<pin::ForceTpl<S>> fext(model.njoints, pin::ForceTpl<S>::Zero());
    for (int leg = 0; leg < 2; ++leg) {
      auto j = leg ? shank_r : shank_l;
      V3 f_world(S(c.force[2 * leg]), S(c.force[2 * leg + 1]), S(0));
      V3 f_local = data.oMi[j].rotation().transpose() * f_world;
      V3 foot(S(0), S(-L2), S(0));
      fext[j] = pin::ForceTpl<S>(f_local, foot.cross(f_local));
    }
    return fext;
  }
  // Pinocchio's ddq back into biped-model's q''.
  std::array<double, 7> ours_of(const Case &c, const VecX &a) const {
    const VecX v = v_of(c);
    const double th = -c.q[2], ct = std::cos(th), st = std::sin(th);
    const double w = double(v[2]);
    const double ax = double(a[0]) - w * double(v[1]), ay = double(a[1]) + w * double(v[0]);
    return {ct * ax - st * ay, st * ax + ct * ay, -double(a[2]), double(a[3]), double(a[5]),
            -double(a[4]), -double(a[6])};
  }
};

static double rel_diff(const std::array<double, 7> &a, const std::array<double, 7> &b) {
  double d = 0, n = 0;
  for (int i = 0; i < 7; ++i) {
    d += (a[i] - b[i]) * (a[i] - b[i]);
    n += b[i] * b[i];
  }
  return std::sqrt(d / n);
}

template <typename F> static double best_ns(size_t n, F &&body) {
  double best = std::numeric_limits<double>::infinity();
  for (int round = 0; round < 200; ++round) {
    auto t0 = std::chrono::steady_clock::now();
    for (size_t i = 0; i < n; ++i) body(i);
    auto t1 = std::chrono::steady_clock::now();
    best = std::min(best, std::chrono::duration<double, std::nano>(t1 - t0).count() / double(n));
  }
  return best;
}

// Keeps the optimiser from dropping a result.
template <typename T> static void keep(const T &x) { asm volatile("" : : "g"(&x) : "memory"); }

template <typename S> static double check_and_time(const std::vector<Case> &cases, const char *name) {
  Biped<S> b;
  typename Biped<S>::Data data(b.model);
  // Agreement: aba with the foot forces against ours; crba + Cholesky + nle against aba.
  double worst_aba = 0, worst_crba = 0;
  for (const Case &c : cases) {
    auto q = b.q_of(c);
    auto v = b.v_of(c);
    auto tau = b.tau_of(c);
    auto fext = b.fext_of(data, c);
    typename Biped<S>::VecX a = pin::aba(b.model, data, q, v, tau, fext);
    worst_aba = std::max(worst_aba, rel_diff(b.ours_of(c, a), c.qdd_ours));
    typename Biped<S>::VecX a0 = pin::aba(b.model, data, q, v, tau);
    pin::crba(b.model, data, q);
    pin::cholesky::decompose(b.model, data);
    typename Biped<S>::VecX rhs = tau - pin::nonLinearEffects(b.model, data, q, v);
    pin::cholesky::solve(b.model, data, rhs);
    worst_crba = std::max(worst_crba, rel_diff(b.ours_of(c, rhs), b.ours_of(c, a0)));
  }
  std::printf("pinocchio %-6s max relative difference: aba (with foot forces) vs biped-model %.2e, "
              "crba+cholesky+nle vs aba %.2e over %zu states\n",
              name, worst_aba, worst_crba, cases.size());

  std::vector<typename Biped<S>::VecX> qs, vs, taus;
  for (const Case &c : cases) {
    qs.push_back(b.q_of(c));
    vs.push_back(b.v_of(c));
    taus.push_back(b.tau_of(c));
  }
  typename Biped<S>::VecX rhs(b.model.nv);
  const size_t n = cases.size();
  double t_aba_local = best_ns(n, [&](size_t i) {
    keep(pin::aba(b.model, data, qs[i], vs[i], taus[i], pin::Convention::LOCAL));
  });
  double t_aba_world = best_ns(n, [&](size_t i) {
    keep(pin::aba(b.model, data, qs[i], vs[i], taus[i], pin::Convention::WORLD));
  });
  double t_crba = best_ns(n, [&](size_t i) {
    pin::crba(b.model, data, qs[i], pin::Convention::WORLD);
    pin::cholesky::decompose(b.model, data);
    rhs = taus[i] - pin::nonLinearEffects(b.model, data, qs[i], vs[i]);
    pin::cholesky::solve(b.model, data, rhs);
    keep(rhs);
  });
  double t_crba_local = best_ns(n, [&](size_t i) {
    pin::crba(b.model, data, qs[i], pin::Convention::LOCAL);
    pin::cholesky::decompose(b.model, data);
    rhs = taus[i] - pin::nonLinearEffects(b.model, data, qs[i], vs[i]);
    pin::cholesky::solve(b.model, data, rhs);
    keep(rhs);
  });
  std::printf("pinocchio_%s_aba_local_ns %.1f\n", name, t_aba_local);
  std::printf("pinocchio_%s_aba_world_ns %.1f\n", name, t_aba_world);
  std::printf("pinocchio_%s_crba_world_ns %.1f\n", name, t_crba);
  std::printf("pinocchio_%s_crba_local_ns %.1f\n", name, t_crba_local);
  return worst_aba;
}

int main(int argc, char **argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: %s STATES.txt\n", argv[0]);
    return 2;
  }
  std::ifstream in(argv[1]);
  std::vector<Case> cases;
  std::string line;
  while (std::getline(in, line)) {
    std::istringstream s(line);
    Case c;
    for (auto &x : c.q) s >> x;
    for (auto &x : c.qd) s >> x;
    for (auto &x : c.torque) s >> x;
    for (auto &x : c.force) s >> x;
    for (auto &x : c.qdd_ours) s >> x;
    if (!s) {
      std::fprintf(stderr, "%s: malformed line %zu\n", argv[1], cases.size() + 1);
      return 2;
    }
    cases.push_back(c);
  }
  if (cases.empty()) {
    std::fprintf(stderr, "%s: no states\n", argv[1]);
    return 2;
  }
  const double worst_double = check_and_time<double>(cases, "double");
  check_and_time<float>(cases, "float");
  if (!(worst_double <= 1e-4)) {
    std::fprintf(stderr, "Pinocchio and biped-model disagree: %.2e relative\n", worst_double);
    return 1;
  }
  return 0;
}
