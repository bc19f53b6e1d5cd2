// Times pinocchio::aba and pinocchio::computeABADerivatives on a serialized model:
// pinocchio_aba <model.bin>; prints "<aba us> <aba derivatives us> <checksum>".
#include <pinocchio/multibody.hpp>
#include <pinocchio/serialization.hpp>
#include <pinocchio/algorithm/aba.hpp>
#include <pinocchio/algorithm/aba-derivatives.hpp>
#include <algorithm>
#include <chrono>
#include <cstdio>
int main(int argc, char** argv){
  pinocchio::Model model; model.loadFromBinary(argv[1]);
  pinocchio::Data data(model);
  Eigen::VectorXd q = Eigen::VectorXd::Constant(model.nq, 0.3), v = Eigen::VectorXd::Constant(model.nv, 0.2), tau = Eigen::VectorXd::Constant(model.nv, 1.0);
  // fastest of R interleaved rounds (the machine may be shared), as benchmarks/fmu_calls.c
  const int R = 10, N = 20000, M = N / 4;
  double acc = 0, t_aba = 1e300, t_der = 1e300;
  for (int r = 0; r < R; ++r) {
    auto a = std::chrono::steady_clock::now();
    for (int k = 0; k < N; ++k) { q[0] += 1e-9; pinocchio::aba(model, data, q, v, tau); acc += data.ddq[8]; }
    auto b = std::chrono::steady_clock::now();
    t_aba = std::min(t_aba, std::chrono::duration<double, std::micro>(b - a).count() / N);
    a = std::chrono::steady_clock::now();
    for (int k = 0; k < M; ++k) {
      q[0] += 1e-9;
      pinocchio::computeABADerivatives(model, data, q, v, tau);  // ddq_dq, ddq_dv, Minv (= d ddq / d tau)
      acc += data.ddq_dq(8, 0) + data.ddq_dv(8, 0) + data.Minv(8, 0);
    }
    b = std::chrono::steady_clock::now();
    t_der = std::min(t_der, std::chrono::duration<double, std::micro>(b - a).count() / M);
  }
  std::printf("%.4f %.4f %g\n", t_aba, t_der, acc);
}
