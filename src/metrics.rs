//! Quality metrics: MSE, PSNR over RGB, PSNR-Y and PSNR-YUV (BT.601 full range), max error, per view.
